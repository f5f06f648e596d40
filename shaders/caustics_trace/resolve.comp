// Step 3, caustics-map traces, records: turns the rays of rays.comp and the tracer's hits
// into CausticsMapHit records of one map (push constant `mode`, as in rays.comp).
//
// Inputs: rays[texel] (pad0 = status, pad1 = cos(incidence) or the parent's Fresnel factor),
// hits[texel], the scene's shading attributes (SceneAttributes: per-instance normal matrix,
// mesh vertices and indices) and the RGB relative IORs. Output: records out[texel] (refracted
// and bounce maps: this channel's slice), or out[texel + k * count] for every channel k <
// channels (reflected map: one ray serves every channel, each with its own reflectance).
// Fresnel factor: 1 - R(cos, 1, ior) refracted, R reflected, the parent's for a bounce; 0
// where no light arrives or under total internal reflection.
// MODE_BOUNCE_EXIT replaces the one-bounce records whose ray met the water (rays.comp traced
// them on, pad0 = STATUS_HIT) by the continuation's hit, with rays.comp's Fresnel factor and
// as distance the path's length in the water: the record's up to the surface, plus the
// continuation's when it heads down (back in, under total internal reflection); other
// records stay.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "optics.glsl"
#include "workload_buffers.glsl"
#include "scene_attributes.glsl"
#include "generated/caustics_trace.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { RESOLVE_PUSH } pc;

CausticsMapHit make_record(GpuRay ray, GpuHit hit, float fresnel) {
    CausticsMapHit r = CausticsMapHit(vec3(0.0), 0.0, vec3(0.0), fresnel, NO_HIT, NO_HIT, ray.pad0, 0u);
    if (ray.pad0 == STATUS_HIT) {
        if (hit.instance == TRACE_MISS) {
            r.status = STATUS_MISS;
        } else {
            r.position = ray.origin + hit.t * ray.direction;
            r.distance = hit.t;
            r.normal = scene_shading_normal(pc.attributes, pc.instance_count, hit.instance,
                                            hit.primitive, hit.barycentrics);
            r.instance = hit.instance;
            r.primitive = hit.primitive;
        }
    }
    return r;
}

void main() {
    uint i = workload_index();
    if (i >= pc.count) {
        return;
    }
    GpuRay ray = pc.rays.rays[i];
    GpuHit hit = pc.hits.hits[i];
    bool lit = ray.pad0 == STATUS_HIT;
    float cos_i = uintBitsToFloat(ray.pad1);
    if (pc.mode == MODE_REFLECTED) {
        for (uint k = 0u; k < pc.channels; ++k) {
            float r = lit ? fresnel_dielectric(cos_i, 1.0, pc.ior[k]) : 0.0;
            pc.records.h[i + k * pc.count] = make_record(ray, hit, r);
        }
    } else if (pc.mode == MODE_BOUNCE_EXIT) {
        if (lit) {
            CausticsMapHit first = pc.records.h[i];
            CausticsMapHit r = make_record(ray, hit, uintBitsToFloat(ray.pad1));
            if (r.status == STATUS_HIT) {
                float in_water_after = dot(ray.direction, first.normal) < 0.0 ? r.distance : 0.0;
                r.distance = first.distance + in_water_after;
            }
            pc.records.h[i] = r;
        }
    } else if (pc.mode == MODE_BOUNCE) {
        pc.records.h[i] = make_record(ray, hit, uintBitsToFloat(ray.pad1));
    } else {
        float t = lit ? 1.0 - fresnel_dielectric(cos_i, 1.0, pc.ior[pc.channel]) : 0.0;
        pc.records.h[i] = make_record(ray, hit, t);
    }
}
