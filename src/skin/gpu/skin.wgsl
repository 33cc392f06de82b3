// The skin moved on the GPU (paper §3.8): reprojection of every point from
// its anchor ellipsoid's new frame, the relaxation's Jacobi iterations
// (eq. 16–17, the normalised sum), the store back into the ellipsoid
// frames, and the area-weighted vertex normals; for a model's own mesh,
// its points' share of their segments' blend (`Skin::follow`) and the
// drawing map from its vertices to the points. One invocation per skin
// point and animal (x: the point, y: the animal of a herd wearing the same
// skin); `skin::gpu` (Rust) packs the buffers and says what each holds.
//
// WebGPU's baseline only: at most seven storage buffers a pipeline (of the
// eight a stage may have), no native-only feature, no infinities or NaN
// relied upon (a step that is not finite is caught by its bits).

struct Params {
    // Skin points.
    points: u32,
    // 1: compressed springs push (wrinkles); 0: their factor is clamped at 0.
    wrinkles: u32,
    // Anchor ellipsoids (slots) per animal.
    anchors: u32,
    // Animals in the herd.
    animals: u32,
    // Segments whose motion from rest follows the anchor slots in `frames`
    // (the follow terms' segments; 0 for a grown skin).
    segments: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

struct Point {
    // The point's anchor ellipsoid, as its place in `frames`.
    slot: u32,
    // Its half-edges in `edges`, and its triangles in `triangles`.
    edge_first: u32,
    edge_end: u32,
    tri_first: u32,
    tri_end: u32,
    // 1 / Σk over its springs and virtual anchor (0 when that is 0).
    inv_ksum: f32,
    // The virtual anchor's k.
    anchor_k: f32,
    // Its follow terms in `edges` are [edge_end, follow_end) (none: equal).
    follow_end: u32,
}

// A half-edge, or (past a point's half-edges) a follow term: `other` the
// segment, `k` its share β.
struct Edge {
    // The point at the other end.
    other: u32,
    // This end's spring constant.
    k: f32,
    // The rest length (the lower end's, as the CPU sweep reads it).
    rest: f32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
// Per animal, per anchor slot, six rows: parameterised → animal frame (3
// rows of a row-major 3×4), then animal → parameterised (3 rows); then per
// followed segment, its motion from rest (3 rows); then one row whose x is
// 1 when the animal moves this frame, 0 when it waits (unseen, or not its
// turn under level of detail: its state and mesh are left as they are).
@group(0) @binding(1) var<storage, read> frames: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> points: array<Point>;
@group(0) @binding(3) var<storage, read> edges: array<Edge>;
// Per point, its triangles (three corners, xyz).
@group(0) @binding(4) var<storage, read> triangles: array<vec4<u32>>;
// [0, n): the virtual anchors (parameterised); [n, 2n): rest positions.
@group(0) @binding(5) var<storage, read> statics: array<vec4<f32>>;
// Per animal, 5n entries: [0, n) the stored local positions
// (parameterised, §3.8); [n, 2n) and [2n, 3n) positions, the two iterates
// of the Jacobi iteration; [3n, 4n) the virtual anchors in the animal
// frame; [4n, 5n) normals.
@group(0) @binding(6) var<storage, read_write> state: array<vec4<f32>>;
// The points by colour of the Gauss–Seidel order: no edge joins two points
// of one colour.
@group(0) @binding(7) var<storage, read> order: array<u32>;

// One colour's run of `order` and the over-relaxation (a dynamic offset
// per colour).
struct Sweep {
    first: u32,
    count: u32,
    omega: f32,
    _pad: u32,
}
@group(1) @binding(0) var<uniform> sweep: Sweep;

const COINCIDENT: f32 = 1e-12;

// The animal this invocation works on: its first state entry and first
// frames row.
var<private> base: u32;
var<private> fbase: u32;

// Enters animal `a`; false past the herd or when it waits this frame.
fn enter(a: u32) -> bool {
    if a >= params.animals {
        return false;
    }
    let rows = params.anchors * 6u + params.segments * 3u;
    base = a * 5u * params.points;
    fbase = a * (rows + 1u);
    return frames[fbase + rows].x != 0.0;
}

fn st(k: u32) -> vec3<f32> {
    return state[base + k].xyz;
}

fn put(k: u32, v: vec3<f32>) {
    state[base + k] = vec4<f32>(v, 0.0);
}

fn to_world(slot: u32, p: vec3<f32>) -> vec3<f32> {
    let r = fbase + slot * 6u;
    let p1 = vec4<f32>(p, 1.0);
    return vec3<f32>(dot(frames[r], p1), dot(frames[r + 1u], p1), dot(frames[r + 2u], p1));
}

fn to_local(slot: u32, p: vec3<f32>) -> vec3<f32> {
    let r = fbase + slot * 6u + 3u;
    let p1 = vec4<f32>(p, 1.0);
    return vec3<f32>(dot(frames[r], p1), dot(frames[r + 1u], p1), dot(frames[r + 2u], p1));
}

// Segment `k`'s motion from rest applied to `p`.
fn segment_motion(k: u32, p: vec3<f32>) -> vec3<f32> {
    if k >= params.segments {
        return p;
    }
    let r = fbase + params.anchors * 6u + k * 3u;
    let p1 = vec4<f32>(p, 1.0);
    return vec3<f32>(dot(frames[r], p1), dot(frames[r + 1u], p1), dot(frames[r + 2u], p1));
}

// Point `i`'s share of the model's own blend, `Σ β S_k r` (`Skin::follow`:
// r its rest position; zero where not finite), as the CPU's reprojection.
fn follow_offset(i: u32) -> vec3<f32> {
    let pt = points[i];
    var c = vec3<f32>(0.0);
    if pt.follow_end > pt.edge_end {
        let r = statics[params.points + i].xyz;
        for (var h = pt.edge_end; h < pt.follow_end; h++) {
            let t = edges[h];
            c += t.k * segment_motion(t.other, r);
        }
        if !finite3(c) {
            c = vec3<f32>(0.0);
        }
    }
    return c;
}

// Whether every component is finite (by the bits: a shader may assume
// there are no infinities or NaN and fold a comparison).
fn finite3(v: vec3<f32>) -> bool {
    let e = bitcast<vec3<u32>>(v) & vec3<u32>(0x7f800000u);
    return all(e != vec3<u32>(0x7f800000u));
}

// Step 4: each point and its virtual anchor from the anchor's new frame,
// plus the point's follow offset.
@compute @workgroup_size(64)
fn reproject(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = params.points;
    let i = id.x;
    if i >= n || !enter(id.y) {
        return;
    }
    let slot = points[i].slot;
    let c = follow_offset(i);
    put(n + i, to_world(slot, st(i)) + c);
    put(3u * n + i, to_world(slot, statics[i].xyz) + c);
}

// Step 5: point `i` stepped from the positions at `src` (eq. 16: each
// spring's displacement (l_p − l_r) / l_p · d, times k; eq. 17 with the
// normalised sum: P += Σ k Dp / Σ k), the step carried `omega` times as
// far.
fn stepped(i: u32, src: u32, omega: f32) -> vec3<f32> {
    let n = params.points;
    let pt = points[i];
    let p = st(src + i);
    var sum = vec3<f32>(0.0);
    for (var h = pt.edge_first; h < pt.edge_end; h++) {
        let e = edges[h];
        let d = st(src + e.other) - p;
        let lp2 = dot(d, d);
        if lp2 > e.rest * e.rest * COINCIDENT {
            var c = 1.0 - e.rest * inverseSqrt(lp2);
            if params.wrinkles == 0u {
                c = max(c, 0.0);
            }
            sum += e.k * c * d;
        } else if e.rest > 0.0 {
            // Coincident: apart by 1 % of the rest length along the
            // rest-pose direction.
            let r = statics[n + i].xyz - statics[n + e.other].xyz;
            let l2 = dot(r, r);
            var dir = vec3<f32>(1.0, 0.0, 0.0);
            if l2 > 0.0 {
                dir = r * inverseSqrt(l2);
            }
            sum += e.k * (0.01 * e.rest) * dir;
        }
    }
    // The virtual anchor: rest length 0, so Dp = k (A − P).
    sum += pt.anchor_k * (st(3u * n + i) - p);
    var step = sum * pt.inv_ksum;
    if !finite3(step) {
        step = vec3<f32>(0.0);
    }
    return p + omega * step;
}

// Step 5 in the Gauss–Seidel order, one colour: its points step in place
// (they never neighbour each other, so none reads another's new position),
// each step carried `omega` times as far (successive over-relaxation).
@compute @workgroup_size(64)
fn gauss_seidel(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= sweep.count || !enter(id.y) {
        return;
    }
    let n = params.points;
    let i = order[sweep.first + id.x];
    put(n + i, stepped(i, n, sweep.omega));
}

// Step 5, one Jacobi iteration from one iterate into the other.
@compute @workgroup_size(64)
fn relax_ab(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = params.points;
    if id.x < n && enter(id.y) {
        put(2u * n + id.x, stepped(id.x, n, 1.0));
    }
}

@compute @workgroup_size(64)
fn relax_ba(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = params.points;
    if id.x < n && enter(id.y) {
        put(n + id.x, stepped(id.x, 2u * n, 1.0));
    }
}

// Step 6: the relaxed point, less its follow offset (added again at the
// next reprojection), stored back in its ellipsoid's frame.
fn store(i: u32, src: u32) {
    put(i, to_local(points[i].slot, st(src + i) - follow_offset(i)));
}

// Step 7: area-weighted vertex normals; a point whose triangles have no
// area keeps its normal.
fn normal(i: u32, src: u32) {
    let n = params.points;
    let pt = points[i];
    var acc = vec3<f32>(0.0);
    for (var t = pt.tri_first; t < pt.tri_end; t++) {
        let c = triangles[t];
        let a = st(src + c.x);
        acc += cross(st(src + c.y) - a, st(src + c.z) - a);
    }
    let l2 = dot(acc, acc);
    // Normal range only (1.1754944e-38: the smallest normal f32).
    if l2 >= 1.1754944e-38 && finite3(vec3<f32>(l2)) {
        put(4u * n + i, acc * inverseSqrt(l2));
    }
}

// Steps 6 and 7 in one pass, from the iterate holding the relaxed
// positions (the store writes the local positions, the normals read the
// positions: neither reads what the other writes).
@compute @workgroup_size(64)
fn finish_a(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = params.points;
    if id.x < n && enter(id.y) {
        store(id.x, n);
        normal(id.x, n);
    }
}

@compute @workgroup_size(64)
fn finish_b(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = params.points;
    if id.x < n && enter(id.y) {
        store(id.x, 2u * n);
        normal(id.x, 2u * n);
    }
}

// Step 8: one animal's positions and normals into its mesh's own vertex
// buffer, in place (Bevy's mesh slab, interleaved: `stride` floats a
// vertex, position and normal at their offsets): vertex `v` is skin point
// `v`, or with a drawing map (a model's own mesh, its seams split) point
// `vertex_point[v]`. Its own pipeline layout: group 0 holds `params` and `state`
// only, so the pass has three storage buffers.
struct MeshLayout {
    // The mesh's first float in the slab.
    base: u32,
    stride: u32,
    position: u32,
    normal: u32,
    // The iterate holding the relaxed positions (in points).
    src: u32,
    // The animal, in the herd.
    animal: u32,
    // Drawn vertices.
    vertices: u32,
    // 1: through `vertex_point`; 0: vertex `v` is point `v`.
    mapped: u32,
}
@group(2) @binding(0) var<uniform> mesh: MeshLayout;
@group(2) @binding(1) var<storage, read_write> slab: array<f32>;
@group(2) @binding(2) var<storage, read> vertex_point: array<u32>;

@compute @workgroup_size(64)
fn write_mesh(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = params.points;
    let v_index = id.x;
    // (Its state only: whether the animal waits this frame is for the
    // recording side, which writes no mesh of a waiting animal.)
    if v_index >= mesh.vertices || mesh.animal >= params.animals {
        return;
    }
    base = mesh.animal * 5u * params.points;
    var i = v_index;
    if mesh.mapped != 0u {
        i = min(vertex_point[v_index], n - 1u);
    }
    let p = st(mesh.src + i);
    let q = st(4u * n + i);
    let v = mesh.base + v_index * mesh.stride;
    slab[v + mesh.position] = p.x;
    slab[v + mesh.position + 1u] = p.y;
    slab[v + mesh.position + 2u] = p.z;
    slab[v + mesh.normal] = q.x;
    slab[v + mesh.normal + 1u] = q.y;
    slab[v + mesh.normal + 2u] = q.z;
}
