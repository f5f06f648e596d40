// The scene's shading attributes for hit records: per instance, the normal matrix and device
// addresses of its mesh's vertices (position, normal) and indices, as built by
// crates/caustics-trace/src/workloads/attributes.rs (SceneAttributes; keep in step with the
// #[repr(C)] InstanceAttributes there, whose asserts guard the 80-byte layout).
// Needs GL_EXT_buffer_reference and optics.glsl.
#ifndef SCENE_ATTRIBUTES_GLSL
#define SCENE_ATTRIBUTES_GLSL

// One mesh vertex in object space: position.xyz, unit normal.xyz.
struct AttributeVertex { vec4 position; vec4 normal; };

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer AttributeVertices {
    AttributeVertex v[];
};

layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer AttributeIndices {
    uint i[];
};

// normal_to_world: the columns of the inverse transpose of the instance's linear part.
struct InstanceAttributes {
    vec4 normal_to_world[3];
    AttributeVertices vertices;
    AttributeIndices indices;
    uint vertex_count;
    uint triangle_count;
    uint pad0;
    uint pad1;
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer InstanceAttributeArray {
    InstanceAttributes a[];
};

// glam's Mat3A * Vec3A: columns weighted by the components, summed in the same order.
vec3 normal_matrix_apply(InstanceAttributes inst, vec3 n) {
    return inst.normal_to_world[0].xyz * n.x + inst.normal_to_world[1].xyz * n.y
        + inst.normal_to_world[2].xyz * n.z;
}

// The world-space geometric normal of `primitive` of `instance` (unit, on the side the
// triangle winds counter-clockwise), as the CPU oracle's Hit::geometric_normal; zero for ids
// outside the table.
vec3 scene_geometric_normal(InstanceAttributeArray table, uint instance_count, uint instance,
                            uint primitive) {
    if (instance >= instance_count) {
        return vec3(0.0);
    }
    InstanceAttributes inst = table.a[instance];
    if (primitive >= inst.triangle_count) {
        return vec3(0.0);
    }
    vec3 a = inst.vertices.v[inst.indices.i[3u * primitive]].position.xyz;
    vec3 b = inst.vertices.v[inst.indices.i[3u * primitive + 1u]].position.xyz;
    vec3 c = inst.vertices.v[inst.indices.i[3u * primitive + 2u]].position.xyz;
    vec3 object_geometric = normalize_or(cross(b - a, c - a), vec3(0.0, 1.0, 0.0));
    return normalize_or(normal_matrix_apply(inst, object_geometric), vec3(0.0, 1.0, 0.0));
}

// Whether the mirror direction `r` of a ray along `incoming` leaves the surface of geometric
// normal `geometric` on the side the ray came from (caustics-reference's mirror_direction):
// an interpolated normal tilted far enough sends it into the surface, where an opaque
// surface sends no light.
bool leaves_surface(vec3 incoming, vec3 r, vec3 geometric) {
    vec3 facing = dot(geometric, incoming) < 0.0 ? geometric : -geometric;
    return dot(r, facing) > 0.0;
}

// The world-space shading normal of `primitive` of `instance` at barycentrics (u, v) (weights
// of corners 1 and 2), as the CPU oracle's Hit::shading_normal: the interpolated object-space
// vertex normal (or the triangle's geometric normal where it vanishes) through the normal
// matrix, unit; zero for ids outside the table.
vec3 scene_shading_normal(InstanceAttributeArray table, uint instance_count, uint instance,
                          uint primitive, vec2 bary) {
    if (instance >= instance_count) {
        return vec3(0.0);
    }
    InstanceAttributes inst = table.a[instance];
    if (primitive >= inst.triangle_count) {
        return vec3(0.0);
    }
    uint i0 = inst.indices.i[3u * primitive];
    uint i1 = inst.indices.i[3u * primitive + 1u];
    uint i2 = inst.indices.i[3u * primitive + 2u];
    AttributeVertex a = inst.vertices.v[i0];
    AttributeVertex b = inst.vertices.v[i1];
    AttributeVertex c = inst.vertices.v[i2];
    vec3 object_geometric = normalize_or(cross(b.position.xyz - a.position.xyz,
                                               c.position.xyz - a.position.xyz), vec3(0.0, 1.0, 0.0));
    vec3 geometric = normalize_or(normal_matrix_apply(inst, object_geometric), vec3(0.0, 1.0, 0.0));
    vec3 n = a.normal.xyz * (1.0 - bary.x - bary.y) + b.normal.xyz * bary.x + c.normal.xyz * bary.y;
    n = normalize_or(n, object_geometric);
    return normalize_or(normal_matrix_apply(inst, n), geometric);
}

#endif
