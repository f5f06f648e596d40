// Ray setup, the robust slab test and the watertight ray-triangle test of the compute-bvh
// backend: a port of crates/caustics-trace/src/cpu/{bvh.rs, watertight.rs} with the same
// operation order, so that the two agree bit for bit wherever the GPU rounds as IEEE does.
//
// `precise` forbids the compiler from fusing a * b + c into one fma: the watertight test
// relies on shared edges being computed from bit-identical inputs in both triangles, and
// on the CPU oracle's unfused arithmetic.
#ifndef CB_WATERTIGHT_GLSL
#define CB_WATERTIGHT_GLSL

#define CB_INF uintBitsToFloat(0x7F800000u)
// 2 gamma(3) for f32, as EXIT_SLACK in bvh.rs.
const float CB_EXIT_SLACK = 2.0 * (3.0 * 5.9604645e-8) / (1.0 - 3.0 * 5.9604645e-8);

// A ray prepared for the box and triangle tests in one space (world or object).
struct CbRaySpace {
    vec3 org;
    vec3 inv_dir;
    bvec3 neg;
    float t_min;
    int kx;
    int ky;
    int kz;
    float sx;
    float sy;
    float sz;
};

// The exact product a * b = p + e (Dekker's two-product with Veltkamp's split). Plain
// multiplies and adds are correctly rounded in Vulkan, but fma() may be evaluated unfused
// (lavapipe does), so the error term cannot come from fma. Valid for |a|, |b| < 1e30.
void cb_two_product(float a, float b, out float p, out float e) {
    precise float pp = a * b;
    precise float ca = 4097.0 * a;
    precise float ah = ca - (ca - a);
    precise float al = a - ah;
    precise float cb = 4097.0 * b;
    precise float bh = cb - (cb - b);
    precise float bl = b - bh;
    precise float ee = ((ah * bh - pp) + ah * bl + al * bh) + al * bl;
    p = pp;
    e = ee;
}

// 1 / x, correctly rounded in practice: Vulkan allows a division 2.5 ulp, the CPU oracle
// rounds correctly, and the shear factors must match it bit for bit for edge hits to agree.
// One Newton step with the exact residual 1 - x r.
float cb_rcp(float x) {
    precise float r = 1.0 / x;
    float ax = abs(x);
    if (!(ax > 1e-30 && ax < 1e30) || isinf(r)) {
        return r;
    }
    float p;
    float e;
    cb_two_product(x, r, p, e);
    precise float residual = (1.0 - p) - e;
    precise float refined = r + r * residual;
    return refined;
}

// 1 / x with a signed infinity for a signed zero, as IEEE division gives on the CPU.
float cb_rcp_or_inf(float x) {
    if (x == 0.0) {
        return uintBitsToFloat(0x7F800000u | (floatBitsToUint(x) & 0x80000000u));
    }
    return cb_rcp(x);
}

bool cb_finite(vec3 v) {
    return !any(isinf(v)) && !any(isnan(v));
}

CbRaySpace cb_ray_space(vec3 o, vec3 d, float t_min) {
    CbRaySpace r;
    vec3 ad = abs(d);
    // The dominant axis becomes the shear's z, so divisions are by the largest component.
    int kz = (ad.x >= ad.y && ad.x >= ad.z) ? 0 : (ad.y >= ad.z ? 1 : 2);
    int kx = kz == 2 ? 0 : kz + 1;
    int ky = kx == 2 ? 0 : kx + 1;
    if (d[kz] < 0.0) {
        int s = kx;
        kx = ky;
        ky = s;
    }
    precise float sz = cb_rcp(d[kz]);
    precise float sx = d[kx] * sz;
    precise float sy = d[ky] * sz;
    r.org = o;
    r.inv_dir = vec3(cb_rcp_or_inf(d.x), cb_rcp_or_inf(d.y), cb_rcp_or_inf(d.z));
    r.neg = lessThan(floatBitsToInt(d), ivec3(0));
    r.t_min = t_min;
    r.kx = kx;
    r.ky = ky;
    r.kz = kz;
    r.sx = sx;
    r.sy = sy;
    r.sz = sz;
    return r;
}

// The robust slab test (Ize 2013): true when the ray's (t_min, t_max) overlaps the box,
// with the entry distance in `entry`. NaN lanes (a parallel ray exactly on a slab plane)
// take the ray's own bounds, as on the CPU.
bool cb_box(vec3 lo, vec3 hi, CbRaySpace r, float t_max, out float entry) {
    vec3 near = mix(lo, hi, r.neg);
    vec3 far = mix(hi, lo, r.neg);
    precise vec3 t_near = (near - r.org) * r.inv_dir;
    precise vec3 t_far0 = (far - r.org) * r.inv_dir;
    vec3 grow = mix(vec3(1.0 - CB_EXIT_SLACK), vec3(1.0 + CB_EXIT_SLACK),
                    greaterThan(t_far0, vec3(0.0)));
    precise vec3 t_far = t_far0 * grow;
    vec3 en = mix(vec3(r.t_min), t_near, greaterThan(t_near, vec3(r.t_min)));
    vec3 ex = mix(vec3(t_max), t_far, lessThan(t_far, vec3(t_max)));
    entry = max(max(en.x, en.y), en.z);
    float exit_t = min(min(ex.x, ex.y), ex.z);
    return entry <= exit_t && entry < CB_INF;
}

// a * b - c * d with the rounding errors of both products added back, so that its sign is
// right where the plain f32 value rounds to zero. The CPU oracle takes this path in f64;
// this is its f32 stand-in (sheared coordinates are far below 1e30).
float cb_edge_exact(float a, float b, float c, float d) {
    float p;
    float ep;
    float q;
    float eq;
    cb_two_product(a, b, p, ep);
    cb_two_product(c, d, q, eq);
    precise float s = (p - q) + (ep - eq);
    return s;
}

// The watertight, double-sided test: true with (t, u, v) when t_min < t < t_max, where
// (u, v) are the weights of corners b and c.
bool cb_intersect(CbRaySpace r, vec3 a, vec3 b, vec3 c, float t_max, out float t,
                  out float bu, out float bv) {
    int kx = r.kx;
    int ky = r.ky;
    int kz = r.kz;
    precise float az = a[kz] - r.org[kz];
    precise float bz = b[kz] - r.org[kz];
    precise float cz = c[kz] - r.org[kz];
    precise float ax = (a[kx] - r.org[kx]) - r.sx * az;
    precise float ay = (a[ky] - r.org[ky]) - r.sy * az;
    precise float bx = (b[kx] - r.org[kx]) - r.sx * bz;
    precise float by = (b[ky] - r.org[ky]) - r.sy * bz;
    precise float cx = (c[kx] - r.org[kx]) - r.sx * cz;
    precise float cy = (c[ky] - r.org[ky]) - r.sy * cz;

    precise float u = cx * by - cy * bx;
    precise float v = ax * cy - ay * cx;
    precise float w = bx * ay - by * ax;
    if (u == 0.0 || v == 0.0 || w == 0.0) {
        u = cb_edge_exact(cx, by, cy, bx);
        v = cb_edge_exact(ax, cy, ay, cx);
        w = cb_edge_exact(bx, ay, by, ax);
    }
    t = 0.0;
    bu = 0.0;
    bv = 0.0;
    if ((u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0)) {
        return false;
    }
    precise float det = u + v + w;
    if (det == 0.0) {
        return false;
    }
    precise float t_scaled = r.sz * ((u * az + v * bz) + w * cz);
    precise float inv_det = cb_rcp(det);
    precise float tt = t_scaled * inv_det;
    if (!(tt > r.t_min && tt < t_max)) {
        return false;
    }
    precise float pu = v * inv_det;
    precise float pv = w * inv_det;
    t = tt;
    bu = pu;
    bv = pv;
    return true;
}

#endif
