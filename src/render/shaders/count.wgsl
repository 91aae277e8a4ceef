// Counting pass: one invocation per run of RUN pixels of a row; each workgroup sums its
// invocations' counts in workgroup atomics and adds them to the view's 4 counters
// (mask, uncovered, boi_outside, covered).

struct ViewParams {
    size: vec2<f32>,
    dims: vec2<u32>,
    base: u32,
}

const RUN: u32 = 16u;

@group(0) @binding(0) var<uniform> view: ViewParams;
@group(1) @binding(0) var coverage: texture_2d<f32>;
@group(1) @binding(1) var mask: texture_2d<u32>;
@group(1) @binding(2) var<storage, read_write> counters: array<atomic<u32>>;

var<workgroup> local: array<atomic<u32>, 4>;

@compute @workgroup_size(16, 16)
fn cs_main(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) li: u32,
) {
    var sums = vec4<u32>(0u, 0u, 0u, 0u);
    let y = gid.y;
    if y < view.dims.y {
        let x0 = gid.x * RUN;
        let x1 = min(x0 + RUN, view.dims.x);
        for (var x = x0; x < x1; x++) {
            let c = textureLoad(coverage, vec2<u32>(x, y), 0);
            let m = textureLoad(mask, vec2<u32>(x, y), 0).r != 0u;
            let covered = c.r > 0.5;
            let boi = c.g > 0.5;
            sums += vec4<u32>(
                select(0u, 1u, m),
                select(0u, 1u, m && !covered),
                select(0u, 1u, boi && !m),
                select(0u, 1u, covered),
            );
        }
    }
    for (var k = 0u; k < 4u; k++) {
        if sums[k] != 0u {
            atomicAdd(&local[k], sums[k]);
        }
    }
    workgroupBarrier();
    if li < 4u {
        let v = atomicLoad(&local[li]);
        if v != 0u {
            atomicAdd(&counters[view.base + li], v);
        }
    }
}
