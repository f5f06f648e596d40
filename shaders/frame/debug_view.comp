// The viewer's debug views (crates/caustics-frame/src/debug_view.rs): one of the frame's own
// buffers drawn as display colours (linear, 0..1) into `dst`, width x height vec4s, w = 1.
// Per mode (DEBUG_*):
//   MAP_POSITIONS, MAP_NORMALS: step 2's caustics map (src: positions, w 1 on water, or
//     normals), `side x side` texels fitted into the image (letterboxed, mid grey outside);
//     positions as (p - lo) / (hi - lo) over the scene's bounds, normals as n / 2 + 1/2,
//     black where the map has no water;
//   TRACED_HITS: step 3's refracted records (src: CausticsMapHit per texel), fitted the
//     same way: a hit in its instance's colour, lit by its normal's tilt toward the light's
//     direction, each other status its own dark colour (docs of DebugView::TracedHits);
//   GATHER_COUNT, GATHER_VARIANCE: the surface gather's statistics of the main branch
//     (src: vec4 per pixel: photons counted, luminance sum, sum of squares): the count on a
//     heat ramp over log2(1 + count) / log2(1 + scale), the relative standard deviation
//     sqrt(sum2) / sum (Poisson) on the ramp over 0..scale; black where no photon counted;
//   COMPRESSION, TESSELLATION: per pixel whose view meets the water (src: the G-buffer's
//     water hits), step 1's ratio of the grid triangle whose rest cell holds the water
//     point (ratios), on the ramp over log2(r) / log2(scale) from -1 to 1, or the hulls'
//     tessellation level ceil(sqrt(r / scale)) in 1..max_factor; grey for a triangle
//     without a beam, black where no water is seen;
//   BEAUTY: the beauty (src) as b / (b + scale), dimmed, under debug_lines.comp's lines.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "denoise.glsl"
#include "generated/shader_types.glsl"
#include "generated/frame.glsl"

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer DebugHits {
    CausticsMapHit h[];
};

layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer DebugFloats {
    float f[];
};

layout(local_size_x = 8, local_size_y = 8) in;

layout(push_constant) uniform Push { DEBUG_VIEW_PUSH } pc;

// A ramp from dark blue through cyan, green and yellow to red, t in 0..1.
vec3 heat(float t) {
    t = clamp(t, 0.0, 1.0);
    vec3 c0 = vec3(0.05, 0.05, 0.35);
    vec3 c1 = vec3(0.0, 0.65, 0.9);
    vec3 c2 = vec3(0.2, 0.85, 0.2);
    vec3 c3 = vec3(0.95, 0.9, 0.1);
    vec3 c4 = vec3(0.9, 0.1, 0.05);
    float s = t * 4.0;
    if (s < 1.0) return mix(c0, c1, s);
    if (s < 2.0) return mix(c1, c2, s - 1.0);
    if (s < 3.0) return mix(c2, c3, s - 2.0);
    return mix(c3, c4, s - 3.0);
}

// A colour per instance, from a hash of its index.
vec3 instance_colour(uint k) {
    uint h = (k + 1u) * 2654435761u;
    return 0.35 + 0.65 * vec3(float(h & 255u), float((h >> 8) & 255u), float((h >> 16) & 255u)) / 255.0;
}

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= pc.width || p.y >= pc.height) {
        return;
    }
    uint i = p.x + pc.width * p.y;
    vec3 c = vec3(0.0);
    if (pc.mode == DEBUG_BEAUTY) {
        // The wireframes' background: the beauty over a white surface's radiance (scale),
        // tone-mapped and dimmed.
        vec3 b = max(pc.src.v[i].xyz, vec3(0.0));
        c = 0.6 * b / (b + pc.scale);
    } else if (pc.mode == DEBUG_COMPRESSION || pc.mode == DEBUG_TESSELLATION) {
        uint n = pc.width * pc.height;
        // Ifs, not ?:, so that no load from the mirror half is issued for a pixel without it.
        if (pc.src.v[n + i].w == 1.0) {
            vec3 w = pc.src.v[i].xyz;
            vec2 q = (w.xz - pc.lo.xy) / pc.lo.zw;
            int cells = int(pc.side) - 1;
            ivec2 cell = clamp(ivec2(floor(q)), ivec2(0), ivec2(cells - 1));
            vec2 f = q - vec2(cell);
            // Cell (i, j)'s triangles: 2c (v00, v01, v11) where f.y >= f.x, 2c + 1 past it.
            uint tri = 2u * uint(cell.x + cells * cell.y) + (f.x > f.y ? 1u : 0u);
            float r = pc.ratios.f[tri];
            if (!(r > 0.0)) {
                c = vec3(0.3);
            } else if (pc.mode == DEBUG_COMPRESSION) {
                c = heat(0.5 + 0.5 * log2(r) / log2(pc.scale));
            } else {
                float cap = float(max(pc.max_factor, 1u));
                float level = clamp(ceil(sqrt(r / pc.scale)), 1.0, cap);
                c = heat(cap > 1.0 ? (level - 1.0) / (cap - 1.0) : 0.0);
            }
        }
    } else if (pc.mode == DEBUG_GATHER_COUNT || pc.mode == DEBUG_GATHER_VARIANCE) {
        vec4 s = pc.src.v[i];
        if (s.x > 0.0) {
            c = pc.mode == DEBUG_GATHER_COUNT
                ? heat(log2(1.0 + s.x) / log2(1.0 + pc.scale))
                : heat(sqrt(max(s.z, 0.0)) / max(s.y, 1e-30) / pc.scale);
        }
    } else {
        // The map's square, fitted into the image.
        float side = float(min(pc.width, pc.height));
        vec2 origin = 0.5 * (vec2(pc.width, pc.height) - side);
        vec2 uv = (vec2(p) + 0.5 - origin) / side;
        if (any(lessThan(uv, vec2(0.0))) || any(greaterThanEqual(uv, vec2(1.0)))) {
            c = vec3(0.18);
        } else {
            uvec2 t = min(uvec2(uv * float(pc.side)), uvec2(pc.side - 1u));
            uint k = t.x + pc.side * t.y;
            if (pc.mode == DEBUG_TRACED_HITS) {
                CausticsMapHit h = pc.hits.h[k];
                if (h.status == STATUS_HIT) {
                    float tilt = abs(dot(normalize(h.normal), pc.light.xyz));
                    c = instance_colour(h.instance) * (0.35 + 0.65 * tilt);
                } else if (h.status == STATUS_SHADOWED) {
                    c = vec3(0.05, 0.05, 0.25);
                } else if (h.status == STATUS_TIR) {
                    c = vec3(0.3, 0.0, 0.3);
                } else if (h.status == STATUS_MISS) {
                    c = vec3(0.25, 0.0, 0.0);
                }
            } else {
                vec4 v = pc.src.v[k];
                bool water = pc.valid.v[k].w > 0.5;
                if (water) {
                    c = pc.mode == DEBUG_MAP_NORMALS
                        ? 0.5 * normalize(v.xyz) + 0.5
                        : (v.xyz - pc.lo.xyz) / max(pc.hi.xyz - pc.lo.xyz, vec3(1e-6));
                }
            }
        }
    }
    pc.dst.v[i] = vec4(clamp(c, 0.0, 1.0), 1.0);
}
