// Forward kinematics of the motion features, for the manifold's joint-position loss. The math
// and the layouts are documented in src/backend/ops/kinematics.rs. Launcher:
// src/backend/gpu/ops/kinematics.rs. Reference: src/backend/cpu/kinematics.rs. One invocation
// per frame walks the chain (parents come before children).

struct Params {
    frames: u32,
    joints: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
// [J, 4]: parent (−1: rotation and position given in the root frame), rest offset
@group(0) @binding(2) var<storage, read> rig: array<f32>;
// [2, 12·J]: std, then mean
@group(0) @binding(3) var<storage, read> denorm: array<f32>;
// forward: positions [N, J, 3]; backward: dL/dpositions
@group(0) @binding(4) var<storage, read_write> pos: array<f32>;
// global rotations [N, J, 9], column-major (written by the forward, read by the backward)
@group(0) @binding(5) var<storage, read_write> rot: array<f32>;
// backward: dL/dx [N, 12·J]
@group(0) @binding(6) var<storage, read_write> dx: array<f32>;

const MAX_JOINTS: u32 = 128u;

fn feature3(row: u32, k: u32) -> vec3<f32> {
    let f = 12u * P.joints;
    let b = row * f + k;
    return vec3<f32>(x[b], x[b + 1u], x[b + 2u]) * vec3<f32>(denorm[k], denorm[k + 1u], denorm[k + 2u])
        + vec3<f32>(denorm[f + k], denorm[f + k + 1u], denorm[f + k + 2u]);
}

fn std3(k: u32) -> vec3<f32> {
    return vec3<f32>(denorm[k], denorm[k + 1u], denorm[k + 2u]);
}

fn offset(j: u32) -> vec3<f32> {
    return vec3<f32>(rig[4u * j + 1u], rig[4u * j + 2u], rig[4u * j + 3u]);
}

// Gram-Schmidt of the two stored columns: (b1, b2, b1 × b2)
fn rotation_6d(a1: vec3<f32>, a2: vec3<f32>) -> mat3x3<f32> {
    let b1 = a1 / length(a1);
    let u2 = a2 - b1 * dot(b1, a2);
    let b2 = u2 / length(u2);
    return mat3x3<f32>(b1, b2, cross(b1, b2));
}

fn load_rot(row: u32, j: u32) -> mat3x3<f32> {
    let b = (row * P.joints + j) * 9u;
    return mat3x3<f32>(vec3<f32>(rot[b], rot[b + 1u], rot[b + 2u]), vec3<f32>(rot[b + 3u], rot[b + 4u], rot[b + 5u]), vec3<f32>(rot[b + 6u], rot[b + 7u], rot[b + 8u]));
}

@compute @workgroup_size(64)
fn fk_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let row = linear_index(wg, nwg, lid, 64u);
    if row >= P.frames {
        return;
    }
    for (var j = 0u; j < P.joints; j++) {
        let local = rotation_6d(feature3(row, 12u * j + 6u), feature3(row, 12u * j + 9u));
        let parent = rig[4u * j];
        var g: mat3x3<f32>;
        var p: vec3<f32>;
        if parent < 0.0 {
            g = local;
            p = feature3(row, 12u * j);
        } else {
            // the parent's values were written by this invocation a few iterations ago
            let q = u32(parent);
            let gq = load_rot(row, q);
            let pb = (row * P.joints + q) * 3u;
            p = vec3<f32>(pos[pb], pos[pb + 1u], pos[pb + 2u]) + gq * offset(j);
            g = gq * local;
        }
        let o = (row * P.joints + j) * 3u;
        pos[o] = p.x;
        pos[o + 1u] = p.y;
        pos[o + 2u] = p.z;
        let b = (row * P.joints + j) * 9u;
        for (var c = 0u; c < 3u; c++) {
            rot[b + 3u * c] = g[c].x;
            rot[b + 3u * c + 1u] = g[c].y;
            rot[b + 3u * c + 2u] = g[c].z;
        }
    }
}

@compute @workgroup_size(64)
fn fk_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let row = linear_index(wg, nwg, lid, 64u);
    if row >= P.frames {
        return;
    }
    var d_g: array<mat3x3<f32>, MAX_JOINTS>;
    var d_p: array<vec3<f32>, MAX_JOINTS>;
    for (var j = 0u; j < P.joints; j++) {
        let o = (row * P.joints + j) * 3u;
        d_p[j] = vec3<f32>(pos[o], pos[o + 1u], pos[o + 2u]);
        d_g[j] = mat3x3<f32>(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));
    }
    let f = 12u * P.joints;
    for (var jj = 0u; jj < P.joints; jj++) {
        let j = P.joints - 1u - jj;
        let a1 = feature3(row, 12u * j + 6u);
        let a2 = feature3(row, 12u * j + 9u);
        let parent = rig[4u * j];
        var d_local: mat3x3<f32>;
        let base = row * f + 12u * j;
        for (var c = 0u; c < 6u; c++) {
            dx[base + c] = 0.0;
        }
        if parent < 0.0 {
            let dp = d_p[j] * std3(12u * j);
            dx[base] = dp.x;
            dx[base + 1u] = dp.y;
            dx[base + 2u] = dp.z;
            d_local = d_g[j];
        } else {
            let q = u32(parent);
            let local = rotation_6d(a1, a2);
            let dpj = d_p[j];
            let dgj = d_g[j];
            let o = offset(j);
            d_p[q] += dpj;
            d_g[q] += mat3x3<f32>(dpj * o.x, dpj * o.y, dpj * o.z) + dgj * transpose(local);
            d_local = transpose(load_rot(row, q)) * dgj;
        }
        // through Gram-Schmidt: b3 = b1 × b2, b2 = u2/|u2|, u2 = a2 − (b1·a2) b1, b1 = a1/|a1|
        let n1 = length(a1);
        let b1 = a1 / n1;
        let u2 = a2 - b1 * dot(b1, a2);
        let n2 = length(u2);
        let b2 = u2 / n2;
        var db1 = d_local[0] + cross(b2, d_local[2]);
        let db2 = d_local[1] + cross(d_local[2], b1);
        let du2 = (db2 - b2 * dot(b2, db2)) / n2;
        let da2 = du2 - b1 * dot(b1, du2);
        db1 -= du2 * dot(b1, a2) + a2 * dot(b1, du2);
        let da1 = (db1 - b1 * dot(b1, db1)) / n1;
        let s1 = da1 * std3(12u * j + 6u);
        let s2 = da2 * std3(12u * j + 9u);
        dx[base + 6u] = s1.x;
        dx[base + 7u] = s1.y;
        dx[base + 8u] = s1.z;
        dx[base + 9u] = s2.x;
        dx[base + 10u] = s2.y;
        dx[base + 11u] = s2.z;
    }
}
