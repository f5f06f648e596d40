//! Lights (KHR_lights_punctual) and perspective cameras of a glTF file, in the file's world
//! space, as the scene model's [`Light`] and [`Camera`].
//!
//! Input: a node with its world transform and the raw JSON (the crate is built without
//! KHR_lights_punctual). Output: the light or camera, or the reason it cannot be used. Lights
//! and cameras shine and look along their node's -Z. Photometric units become radiometric
//! ones by the 683 lm/W that Blender's exporter multiplies by in its default (Standard)
//! lighting mode, so a Blender sun of S W/m^2 becomes irradiance S and a spot of P W becomes
//! P / (4 pi) W/sr.

use glam::{Affine3A, Vec3};
use gltf::json::Value;

use super::super::model::{Camera, Light};

/// Lumens per watt of KHR_lights_punctual's photometric units (lux, candela).
const LUMENS_PER_WATT: f32 = 683.0;

/// The name shown for a light or camera: its node's name, else its own, else `kind N`.
fn name(node: &gltf::Node, own: Option<&str>, kind: &str, index: usize) -> String {
    node.name()
        .or(own)
        .map_or_else(|| format!("{kind} {index}"), str::to_owned)
}

/// The light attached to `node`, if any: `Ok` with its name and light, or `Err` with why it
/// cannot be the scene's light.
pub(super) fn light(
    node: &gltf::Node,
    world: Affine3A,
    raw: &Value,
) -> Option<Result<(String, Light), String>> {
    let index = raw
        .get("nodes")?
        .get(node.index())
        .and_then(|n| super::data::extension(n, "KHR_lights_punctual"))?
        .get("light")?
        .as_u64()? as usize;
    let Some(light) = raw
        .get("extensions")
        .and_then(|e| e.get("KHR_lights_punctual"))
        .and_then(|e| e.get("lights"))
        .and_then(|l| l.get(index))
    else {
        return Some(Err(format!(
            "node {} refers to light {index}, which does not exist",
            node.index()
        )));
    };
    let name = name(
        node,
        light.get("name").and_then(Value::as_str),
        "light",
        index,
    );
    Some(
        convert_light(light, world)
            .map(|l| (name.clone(), l))
            .map_err(|e| format!("light `{name}` (KHR_lights_punctual light {index}) {e}")),
    )
}

fn number(object: &Value, key: &str, default: f32) -> Result<f32, String> {
    match object.get(key) {
        None => Ok(default),
        Some(v) => v
            .as_f64()
            .map(|v| v as f32)
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("has a `{key}` that is not a finite number")),
    }
}

fn convert_light(light: &Value, world: Affine3A) -> Result<Light, String> {
    let colour = match light.get("color") {
        None => Vec3::ONE,
        Some(c) => c
            .as_array()
            .filter(|a| a.len() == 3)
            .and_then(|a| {
                let v: Option<Vec<f32>> = a.iter().map(|x| x.as_f64().map(|x| x as f32)).collect();
                v.map(|v| Vec3::new(v[0], v[1], v[2]))
            })
            .filter(|c| c.is_finite() && c.min_element() >= 0.0)
            .ok_or("has a `color` that is not three finite numbers >= 0")?,
    };
    let intensity = number(light, "intensity", 1.0)?;
    if intensity < 0.0 {
        return Err(format!("has intensity {intensity}, which must be >= 0"));
    }
    let radiometric = colour * intensity / LUMENS_PER_WATT;
    let Some(direction) = world.transform_vector3(Vec3::NEG_Z).try_normalize() else {
        return Err("has a node transform that collapses its direction (scale 0)".to_owned());
    };
    match light.get("type").and_then(Value::as_str) {
        Some("directional") => Ok(Light::Directional {
            direction,
            irradiance: radiometric,
        }),
        Some("spot") => {
            let spot = light.get("spot").unwrap_or(&Value::Null);
            let outer = number(spot, "outerConeAngle", std::f32::consts::FRAC_PI_4)?;
            let cone_angle_deg = outer.to_degrees();
            if !(cone_angle_deg > 0.0 && cone_angle_deg <= 90.0) {
                return Err(format!(
                    "has outerConeAngle {outer} rad, outside (0, pi/2] as glTF requires"
                ));
            }
            Ok(Light::Spot {
                position: world.transform_point3(Vec3::ZERO),
                direction,
                cone_angle_deg,
                intensity: radiometric,
            })
        }
        Some("point") => Err(
            "is a point light; the renderer's lights are directional or spot (export a sun or a \
             spot light instead)"
                .to_owned(),
        ),
        other => Err(format!(
            "has type {other:?}; KHR_lights_punctual's types are directional, spot and point"
        )),
    }
}

/// The camera attached to `node`, if any: `Ok` with its name and camera, or `Err` with why
/// it cannot be a camera preset.
pub(super) fn camera(
    node: &gltf::Node,
    world: Affine3A,
) -> Option<Result<(String, Camera), String>> {
    let camera = node.camera()?;
    let name = name(node, camera.name(), "camera", camera.index());
    let what = format!("camera `{name}` (glTF camera {})", camera.index());
    let gltf::camera::Projection::Perspective(p) = camera.projection() else {
        return Some(Err(format!(
            "{what} is orthographic; the renderer's cameras are perspective"
        )));
    };
    let fov_y_deg = p.yfov().to_degrees();
    if !(fov_y_deg > 0.0 && fov_y_deg < 180.0) {
        return Some(Err(format!(
            "{what} has yfov {} rad, outside (0, pi)",
            p.yfov()
        )));
    }
    let position = world.transform_point3(Vec3::ZERO);
    let Some(view) = world.transform_vector3(Vec3::NEG_Z).try_normalize() else {
        return Some(Err(format!(
            "{what} has a node transform that collapses its view direction (scale 0)"
        )));
    };
    // The renderer's cameras keep +Y up (the same rule as a scene file's cameras).
    if view.y.abs() > 0.9999 {
        return Some(Err(format!(
            "{what} looks straight up or down, which leaves its orientation undefined with +Y up; \
             tilt it slightly"
        )));
    }
    Some(Ok((
        name,
        Camera {
            position,
            look_at: position + view,
            fov_y_deg,
        },
    )))
}
