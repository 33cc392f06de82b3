//! Simple points of the marching cubes' digital topology: samples whose
//! change from air to inside changes neither the pieces, the handles nor
//! the cavities of the isosurface.
//!
//! [`extract`](super::super::isosurface::extract) keeps two inside samples
//! diagonal on a cube face apart, so inside is 6-connected and air
//! 18-connected (two air samples diagonal across a cube's body are apart
//! too: each gets its own cap). For that pair, Bertrand and Malandain's
//! characterisation ("A new characterization of three-dimensional simple
//! points", Pattern Recognition Letters 15, 1994) says a sample `x` is
//! simple for the inside set `X` exactly when
//! - `T6+(x, X) = 1`: the 6-connected pieces of what of `X` among `x`'s 26
//!   neighbours is at most three 6-steps from one of its 6 face neighbours
//!   are one (a path through a corner sample joins, so the 18 neighbours
//!   alone are not enough), and
//! - `T18(x, X̄) = 1`: the 18-connected pieces of the air among `x`'s 18
//!   neighbours, with the corner samples 18-adjacent to those, are one.
//!
//! Tested against the extracted surface itself (its Euler characteristic
//! and pieces unchanged after every simple sample is added).

/// Bit of the centre sample in a 3×3×3 neighbourhood (`x + 3y + 9z`).
pub const CENTRE: u32 = 13;

/// The neighbourhood's bit masks: the 6 face, 12 edge and 8 corner
/// samples, and per sample the samples 6- and 18-adjacent to it (never
/// itself or the centre).
struct Masks {
    face: u32,
    edge: u32,
    corner: u32,
    adj6: [u32; 27],
    adj18: [u32; 27],
}

const fn offset(p: u32) -> [i32; 3] {
    [
        (p % 3) as i32 - 1,
        ((p / 3) % 3) as i32 - 1,
        (p / 9) as i32 - 1,
    ]
}

const fn nonzero(d: [i32; 3]) -> u32 {
    (d[0] != 0) as u32 + (d[1] != 0) as u32 + (d[2] != 0) as u32
}

const MASKS: Masks = {
    let mut m = Masks {
        face: 0,
        edge: 0,
        corner: 0,
        adj6: [0; 27],
        adj18: [0; 27],
    };
    let mut p = 0;
    while p < 27 {
        let a = offset(p);
        match nonzero(a) {
            1 => m.face |= 1 << p,
            2 => m.edge |= 1 << p,
            3 => m.corner |= 1 << p,
            _ => {}
        }
        let mut q = 0;
        while q < 27 {
            let b = offset(q);
            let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
            let near = d[0].abs() <= 1 && d[1].abs() <= 1 && d[2].abs() <= 1;
            if near && p != q && q != CENTRE && p != CENTRE {
                let n = nonzero(d);
                if n == 1 {
                    m.adj6[p as usize] |= 1 << q;
                }
                if n <= 2 {
                    m.adj18[p as usize] |= 1 << q;
                }
            }
            q += 1;
        }
        p += 1;
    }
    m
};

/// The pieces of `members` (connected through `adj`) that hold a bit of
/// `seeds`, up to 2.
fn pieces(members: u32, seeds: u32, adj: &[u32; 27]) -> u32 {
    let mut left = members;
    let mut count = 0;
    while left & seeds != 0 && count < 2 {
        let mut piece = 1u32 << (left & seeds).trailing_zeros();
        let mut front = piece;
        while front != 0 {
            let mut grown = 0;
            let mut f = front;
            while f != 0 {
                grown |= adj[f.trailing_zeros() as usize];
                f &= f - 1;
            }
            front = grown & left & !piece;
            piece |= front;
        }
        left &= !piece;
        count += 1;
    }
    count
}

/// Whether the centre of `inside` (bit `x + 3y + 9z` set for inside
/// samples; samples beyond the grid are air) is simple: turning it inside
/// changes no piece, handle or cavity of the surface.
#[cfg(test)]
pub fn is_simple(inside: u32) -> bool {
    numbers(inside) == (1, 1)
}

/// The topological numbers `(T6+(x, X), T18(x, X̄))` of the centre of
/// `inside`, each counted up to 2: `T6` 0 means the centre would be a new
/// piece, 2 that it would join pieces or close a handle; `T18` 0 that it is
/// a cavity of one sample, 2 that it would close one or cut a handle's
/// hole.
pub fn numbers(inside: u32) -> (u32, u32) {
    let m = &MASKS;
    let n26 = ((1 << 27) - 1) & !(1 << CENTRE);
    // The geodesic neighbourhood of 6+ connectivity: up to three 6-steps
    // from the inside face neighbours without leaving the 26 (a path
    // through a corner joins pieces too).
    let inside = inside & n26;
    let mut geodesic = inside & m.face;
    for _ in 0..2 {
        let mut reach = 0;
        let mut g = geodesic;
        while g != 0 {
            reach |= m.adj6[g.trailing_zeros() as usize];
            g &= g - 1;
        }
        geodesic |= reach & inside;
    }
    let t6 = pieces(geodesic, geodesic, &m.adj6);
    let n18 = m.face | m.edge;
    let air = !inside & n26;
    let air18 = air & n18;
    let mut reach = 0;
    let mut a = air18;
    while a != 0 {
        reach |= m.adj18[a.trailing_zeros() as usize];
        a &= a - 1;
    }
    let members = air18 | (air & reach);
    (t6, pieces(members, members, &m.adj18))
}

/// Slots of [`Remembered`] (a power of two): 64 Ki of 8 bytes, half the
/// L2 cache of most CPUs.
const REMEMBERED: usize = 1 << 16;

/// [`numbers`]' verdict for a growing ball ([`super::balls`]: joins one
/// piece, `T6 = 1`, and closes no handle, `T18 ≤ 1`), remembered per
/// neighbourhood in a direct-mapped table. A growing front meets the same
/// few thousand neighbourhoods again and again (measured on the cat at 256
/// cells: four pops in five found theirs), and each is the same answer
/// bit for bit, so only the time changes.
pub(super) struct Remembered {
    /// Per slot the neighbourhood and a set bit 63 (0 for empty) in the
    /// high half, the verdict in bit 0.
    slots: Vec<u64>,
}

impl Remembered {
    pub(super) fn new() -> Self {
        Self {
            slots: vec![0; REMEMBERED],
        }
    }

    /// Whether the centre of `inside` may join the ball: `T6 = 1` and
    /// `T18 ≤ 1` (a lone air sample enclosed by the ball fills too).
    #[inline]
    pub(super) fn grows(&mut self, inside: u32) -> bool {
        let key = (u64::from(inside) | 1 << 31) << 32;
        // Fibonacci hashing: the high bits of the product.
        let slot = (inside.wrapping_mul(0x9E37_79B1) >> 16) as usize % REMEMBERED;
        let entry = self.slots[slot];
        if entry & !1 == key {
            return entry & 1 == 1;
        }
        let (t6, t18) = numbers(inside);
        let grows = t6 == 1 && t18 <= 1;
        self.slots[slot] = key | u64::from(grows);
        grows
    }
}
