// The scene's shading attributes for hit records: per instance, the normal matrix and device
// addresses of its mesh's vertices (position, normal) and indices, as built by
// crates/caustics-trace/src/workloads/attributes.rs (SceneAttributes; the 80-byte
// InstanceAttributes record's members are generated from the Rust struct there).
// Needs GL_EXT_buffer_reference and optics.glsl.
#ifndef SCENE_ATTRIBUTES_GLSL
#define SCENE_ATTRIBUTES_GLSL

#include "generated/scene_attributes.glsl"

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer AttributeVertices {
    AttributeVertex v[];
};

layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer AttributeIndices {
    uint i[];
};

// normal_to_world: the columns of the inverse transpose of the instance's linear part.
struct InstanceAttributes { INSTANCE_ATTRIBUTES };

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer InstanceAttributeArray {
    InstanceAttributes a[];
};

// glam's Mat3A * Vec3A: columns weighted by the components, summed in the same order.
vec3 normal_matrix_apply(InstanceAttributes inst, vec3 n) {
    return inst.normal_to_world[0].xyz * n.x + inst.normal_to_world[1].xyz * n.y
        + inst.normal_to_world[2].xyz * n.z;
}

// The world-space normals of `primitive` of `instance` at barycentrics (u, v) (weights of
// corners 1 and 2), as the CPU oracle's Hit: `geometric`, the triangle's unit normal on the
// side it winds counter-clockwise, and `shading`, the interpolated object-space vertex normal
// (or the geometric one where it vanishes) through the normal matrix, unit. False, both
// zero, for ids outside the table.
bool scene_normals(InstanceAttributeArray table, uint instance_count, uint instance,
                   uint primitive, vec2 bary, out vec3 shading, out vec3 geometric) {
    shading = vec3(0.0);
    geometric = vec3(0.0);
    if (instance >= instance_count) {
        return false;
    }
    InstanceAttributes inst = table.a[instance];
    if (primitive >= inst.triangle_count) {
        return false;
    }
    uint i0 = inst.indices.i[3u * primitive];
    uint i1 = inst.indices.i[3u * primitive + 1u];
    uint i2 = inst.indices.i[3u * primitive + 2u];
    AttributeVertex a = inst.vertices.v[i0];
    AttributeVertex b = inst.vertices.v[i1];
    AttributeVertex c = inst.vertices.v[i2];
    vec3 object_geometric = normalize_or(cross(b.position.xyz - a.position.xyz,
                                               c.position.xyz - a.position.xyz), vec3(0.0, 1.0, 0.0));
    geometric = normalize_or(normal_matrix_apply(inst, object_geometric), vec3(0.0, 1.0, 0.0));
    vec3 n = a.normal.xyz * (1.0 - bary.x - bary.y) + b.normal.xyz * bary.x + c.normal.xyz * bary.y;
    n = normalize_or(n, object_geometric);
    shading = normalize_or(normal_matrix_apply(inst, n), geometric);
    return true;
}

// The shading normal of scene_normals alone.
vec3 scene_shading_normal(InstanceAttributeArray table, uint instance_count, uint instance,
                          uint primitive, vec2 bary) {
    vec3 shading;
    vec3 geometric;
    scene_normals(table, instance_count, instance, primitive, bary, shading, geometric);
    return shading;
}

// The geometric normal of scene_normals alone.
vec3 scene_geometric_normal(InstanceAttributeArray table, uint instance_count, uint instance,
                            uint primitive) {
    vec3 shading;
    vec3 geometric;
    scene_normals(table, instance_count, instance, primitive, vec2(0.0), shading, geometric);
    return geometric;
}

// Whether the mirror direction `r` of a ray along `incoming` leaves the surface of geometric
// normal `geometric` on the side the ray came from (caustics-reference's mirror_direction):
// an interpolated normal tilted far enough sends it into the surface, where an opaque
// surface sends no light.
bool leaves_surface(vec3 incoming, vec3 r, vec3 geometric) {
    vec3 facing = dot(geometric, incoming) < 0.0 ? geometric : -geometric;
    return dot(r, facing) > 0.0;
}

#endif
