//! The device's own time for a stretch of recorded work: two timestamp
//! queries, written by an empty compute pass before the work and one after
//! (the WebGPU `timestamp-query` feature: timestamps at pass boundaries,
//! not inside encoders), resolved and read back a frame or more later
//! without waiting.

use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};

/// Nothing in flight: the next stretch may be timed.
const IDLE: u8 = 0;
/// The read-back buffer waits on its map.
const PENDING: u8 = 1;
/// The read-back buffer is mapped: the figure can be read.
const MAPPED: u8 = 2;

/// Times GPU work between [`GpuTimer::begin`] and [`GpuTimer::end`], one
/// stretch in flight at a time (frames recorded while one is in flight go
/// untimed), read with [`GpuTimer::take`] once the device is done with it.
/// Needs `wgpu::Features::TIMESTAMP_QUERY` ([`GpuTimer::new`] gives `None`
/// without it).
#[derive(Debug)]
pub struct GpuTimer {
    queries: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    read: wgpu::Buffer,
    /// Nanoseconds per timestamp tick.
    period: f32,
    state: Arc<AtomicU8>,
    /// Whether `begin` wrote this stretch's first timestamp.
    open: bool,
}

impl GpuTimer {
    /// A timer on `device`, or `None` where it has no timestamp queries.
    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> Option<Self> {
        if !device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            return None;
        }
        let queries = device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("bevy_fauna skin timer"),
            ty: wgpu::QueryType::Timestamp,
            count: 2,
        });
        let buffer = |label, usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: 16,
                usage,
                mapped_at_creation: false,
            })
        };
        Some(Self {
            queries,
            resolve: buffer(
                "bevy_fauna skin timer resolve",
                wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            ),
            read: buffer(
                "bevy_fauna skin timer read",
                wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            ),
            period: queue.get_timestamp_period(),
            state: Arc::new(AtomicU8::new(IDLE)),
            open: false,
        })
    }

    /// Starts timing what is recorded into `encoder` next, unless a
    /// stretch is still in flight (then this one goes untimed).
    pub fn begin(&mut self, encoder: &mut wgpu::CommandEncoder) {
        self.open = self.state.load(Ordering::Acquire) == IDLE;
        if self.open {
            self.mark(encoder, 0);
        }
    }

    /// Ends the stretch [`GpuTimer::begin`] started: the second timestamp,
    /// the two resolved and copied for reading, the read-back mapped once
    /// the encoder's commands are submitted.
    pub fn end(&mut self, encoder: &mut wgpu::CommandEncoder) {
        if !std::mem::take(&mut self.open) {
            return;
        }
        self.mark(encoder, 1);
        encoder.resolve_query_set(&self.queries, 0..2, &self.resolve, 0);
        encoder.copy_buffer_to_buffer(&self.resolve, 0, &self.read, 0, 16);
        self.state.store(PENDING, Ordering::Release);
        let state = self.state.clone();
        encoder.map_buffer_on_submit(&self.read, wgpu::MapMode::Read, .., move |r| {
            // A failed map frees the timer for the next stretch.
            let to = if r.is_ok() { MAPPED } else { IDLE };
            state.store(to, Ordering::Release);
        });
    }

    /// The last timed stretch's device time in milliseconds, once the
    /// device has finished it and its map has come (the device polled, as
    /// every frame's submit does); `None` before that. Frees the timer for
    /// the next stretch.
    pub fn take(&mut self) -> Option<f64> {
        if self.state.load(Ordering::Acquire) != MAPPED {
            return None;
        }
        let ticks = {
            let bytes = self.read.slice(..).get_mapped_range();
            let t = |k: usize| {
                let mut b = [0u8; 8];
                b.copy_from_slice(&bytes[8 * k..8 * k + 8]);
                u64::from_le_bytes(b)
            };
            t(1).saturating_sub(t(0))
        };
        self.read.unmap();
        self.state.store(IDLE, Ordering::Release);
        Some(ticks as f64 * f64::from(self.period) * 1e-6)
    }

    /// An empty compute pass writing timestamp `index` at its start.
    fn mark(&self, encoder: &mut wgpu::CommandEncoder, index: u32) {
        let _pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("bevy_fauna skin timer"),
            timestamp_writes: Some(wgpu::ComputePassTimestampWrites {
                query_set: &self.queries,
                beginning_of_pass_write_index: Some(index),
                end_of_pass_write_index: None,
            }),
        });
    }
}
