//! The scene values a viewer changes live ([`LiveControls`]): the light's direction and
//! power, the medium, the water's IOR and dispersion, the FFT ocean's wind, and whether the
//! objects move; applied to a scene ([`LiveControls::apply`]) and written back into its
//! scene file's text ([`write_live_values`]), so that a scene saved from the viewer renders
//! as the viewer showed it.
//!
//! Inputs: a validated [`Scene`] (and, to save, the text it was parsed from). Outputs: a new
//! [`Scene`], or the text with `[light]` and the medium's coefficients (and its phase, when
//! Henyey-Greenstein) rewritten, the `[water]` keys `ior`
//! (and the ocean's `wind_speed`, `wind_direction`, `choppiness`) and the `[render]` toggles
//! (`bounce`, `reflected`, `denoise`, `caustics_map`, `max_tessellation`) set and, with the objects
//! stopped, every object's `animation` removed; every other line, comment included, is kept.
//! Invariant: parsing the written text gives the applied scene's values bit for bit (floats
//! are written so that they read back as the same f32, and directions are normalised to the
//! parser's fixed point).

use glam::Vec3;
use toml_edit::{Array, DocumentMut, InlineTable, Item, Table, Value};

use crate::phase::PhaseFunction;

use super::model::{Light, Scene, SurfaceKind};

/// The dispersion a scene without its own gets when it is turned on: water's refractive
/// index at 656, 589 and 486 nm minus that at 589 nm (1.3311, 1.3330, 1.3371).
pub const WATER_DISPERSION: Vec3 = Vec3::new(-0.0019, 0.0, 0.0041);

/// The FFT ocean's wind.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wind {
    /// m/s, > 0.
    pub speed: f32,
    pub direction_deg: f32,
    /// >= 0.
    pub choppiness: f32,
}

/// What the viewer's scene controls set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LiveControls {
    /// The direction toward the light (the sun, or back along a spot's axis): azimuth in
    /// degrees from +z toward +x, and elevation above the horizon, -90 to 90.
    pub light_azimuth_deg: f32,
    pub light_elevation_deg: f32,
    /// The sun's irradiance (W/m^2) or the spot's intensity (W/sr), RGB, >= 0.
    pub light_power: Vec3,
    /// The medium's coefficients, 1/m, >= 0.
    pub scattering: Vec3,
    pub absorption: Vec3,
    /// Henyey-Greenstein mean cosine, in (-1, 1); `None` for another phase function, which
    /// the controls leave as it is.
    pub phase_g: Option<f32>,
    /// The water's IOR (green; the red and blue follow with dispersion on).
    pub ior: f32,
    pub dispersion: bool,
    /// `None` unless the surface is an FFT ocean.
    pub wind: Option<Wind>,
    /// Whether the objects that have an animation move.
    pub animation: bool,
}

impl LiveControls {
    /// The controls as `scene` sets them.
    pub fn of(scene: &Scene) -> LiveControls {
        let (toward, light_power) = match scene.light {
            Light::Directional {
                direction,
                irradiance,
            } => (-direction, irradiance),
            Light::Spot {
                direction,
                intensity,
                ..
            } => (-direction, intensity),
        };
        let phase_g = match scene.medium.phase {
            PhaseFunction::HenyeyGreenstein { g } => Some(g),
            _ => None,
        };
        LiveControls {
            light_azimuth_deg: toward.x.atan2(toward.z).to_degrees(),
            light_elevation_deg: toward.y.clamp(-1.0, 1.0).asin().to_degrees(),
            light_power,
            scattering: scene.medium.scattering,
            absorption: scene.medium.absorption,
            phase_g,
            ior: scene.water.ior.y,
            dispersion: scene.water.has_dispersion(),
            wind: match &scene.water.surface {
                SurfaceKind::Fft(o) => Some(Wind {
                    speed: o.wind_speed,
                    direction_deg: o.wind_direction_deg,
                    choppiness: o.choppiness,
                }),
                _ => None,
            },
            animation: scene.objects.iter().any(|o| o.animation.is_some()),
        }
    }

    /// The direction light travels for these angles, before normalisation: what a saved
    /// scene file holds, so that the parser's normalisation gives [`Self::light_direction`]
    /// exactly.
    pub fn light_direction_written(&self) -> Vec3 {
        let (az, el) = (
            self.light_azimuth_deg.to_radians(),
            self.light_elevation_deg.to_radians(),
        );
        -Vec3::new(el.cos() * az.sin(), el.sin(), el.cos() * az.cos())
    }

    /// The unit direction light travels for these angles, normalised as the scene parser
    /// normalises a file's direction.
    pub fn light_direction(&self) -> Vec3 {
        let d = self.light_direction_written();
        d.try_normalize().unwrap_or(Vec3::NEG_Y)
    }

    /// `base` with these controls: the light, the medium, the water's IOR (with
    /// dispersion, `base`'s own spread, else [`WATER_DISPERSION`]), the ocean's wind and the
    /// objects' animations (kept as `base` has them, or none). Errors name a value out of
    /// range.
    pub fn apply(&self, base: &Scene) -> Result<Scene, String> {
        let finite = |v: Vec3| v.is_finite() && v.min_element() >= 0.0;
        if !(-90.0..=90.0).contains(&self.light_elevation_deg)
            || !self.light_azimuth_deg.is_finite()
        {
            return Err(format!(
                "light elevation {} / azimuth {}: use an elevation from -90 to 90 degrees",
                self.light_elevation_deg, self.light_azimuth_deg
            ));
        }
        for (name, v) in [
            ("light power", self.light_power),
            ("scattering", self.scattering),
            ("absorption", self.absorption),
        ] {
            if !finite(v) {
                return Err(format!("{name} {v}: use finite values >= 0"));
            }
        }
        if let Some(g) = self.phase_g
            && !(g > -1.0 && g < 1.0)
        {
            return Err(format!("phase g {g}: use a value in (-1, 1)"));
        }
        if !(self.ior >= 1.0 && self.ior <= 3.0) {
            return Err(format!("IOR {}: use a value from 1 to 3", self.ior));
        }
        let mut scene = base.clone();
        // What the controls leave as `base` has it stays bit for bit (the angles' round trip
        // would move the direction by a rounding, the IOR's spread the channels).
        let unchanged = LiveControls::of(base);
        let base_direction = match base.light {
            Light::Directional { direction, .. } | Light::Spot { direction, .. } => direction,
        };
        let direction = match (self.light_azimuth_deg, self.light_elevation_deg)
            == (unchanged.light_azimuth_deg, unchanged.light_elevation_deg)
        {
            true => base_direction,
            false => self.light_direction(),
        };
        scene.light = match base.light {
            Light::Directional { .. } => Light::Directional {
                direction,
                irradiance: self.light_power,
            },
            Light::Spot {
                position,
                cone_angle_deg,
                ..
            } => Light::Spot {
                position,
                direction,
                cone_angle_deg,
                intensity: self.light_power,
            },
        };
        scene.medium.scattering = self.scattering;
        scene.medium.absorption = self.absorption;
        if let Some(g) = self.phase_g {
            scene.medium.phase = PhaseFunction::HenyeyGreenstein { g };
        }
        let spread = match base.water.has_dispersion() {
            true => base.water.ior - Vec3::splat(base.water.ior.y),
            false => WATER_DISPERSION,
        };
        scene.water.ior = match (self.ior, self.dispersion) == (unchanged.ior, unchanged.dispersion)
        {
            true => base.water.ior,
            false if self.dispersion => Vec3::splat(self.ior) + spread,
            false => Vec3::splat(self.ior),
        };
        if let (SurfaceKind::Fft(ocean), Some(w)) = (&mut scene.water.surface, self.wind) {
            let speed_ok = w.speed > 0.0 && w.speed.is_finite();
            let choppiness_ok = w.choppiness >= 0.0 && w.choppiness.is_finite();
            if !speed_ok || !choppiness_ok || !w.direction_deg.is_finite() {
                return Err(format!(
                    "wind {} m/s, choppiness {}: use a speed > 0 and a choppiness >= 0",
                    w.speed, w.choppiness
                ));
            }
            ocean.wind_speed = w.speed;
            ocean.wind_direction_deg = w.direction_deg;
            ocean.choppiness = w.choppiness;
        }
        if !self.animation {
            for o in &mut scene.objects {
                o.animation = None;
            }
        }
        Ok(scene)
    }
}

/// A float that reads back as exactly `x`: its shortest form when the parser's f64 read
/// rounds that to `x`, else `x` widened.
fn float(x: f32) -> Value {
    let short: f64 = format!("{x}").parse().unwrap_or(f64::from(x));
    Value::from(if short as f32 == x {
        short
    } else {
        f64::from(x)
    })
}

/// Sets `key` of `table` to `value`, keeping the key's comments and the value's trailing one.
fn set(table: &mut Table, key: &str, mut value: Value) {
    if let Some(old) = table.get(key).and_then(Item::as_value) {
        *value.decor_mut() = old.decor().clone();
    }
    table[key] = Item::Value(value);
}

fn vec3(v: Vec3) -> Value {
    let mut a = Array::new();
    for c in v.to_array() {
        a.push(float(c));
    }
    Value::Array(a)
}

/// `text` (the scene file `base` was parsed from) with the live values in which `scene` (made
/// from `base`) differs written in: see the module header; a table or key whose values are
/// `base`'s is left as written. `controls`, when they made `scene` ([`LiveControls::apply`]),
/// give the light's direction as written before normalisation, so that the file parses to
/// `scene`'s direction bit for bit. Errors when `text` is not a TOML document.
pub fn write_live_values(
    text: &str,
    base: &Scene,
    scene: &Scene,
    controls: Option<&LiveControls>,
) -> Result<String, String> {
    let written = |direction: Vec3| match controls {
        Some(c) if c.light_direction() == direction => c.light_direction_written(),
        _ => direction,
    };
    let mut doc: DocumentMut = text
        .parse()
        .map_err(|e| format!("the scene file is not TOML: {e}"))?;
    // The light's table is kept (its comments sit on its keys), its keys set for the light's
    // kind and the others (a glTF `from`, the other kind's) removed.
    if scene.light != base.light {
        write_light(&mut doc, scene, written)?;
    }
    if scene.medium != base.medium {
        write_medium(&mut doc, scene)?;
    }
    write_water(&mut doc, base, scene)?;
    write_render(&mut doc, base, scene)?;
    let stopped = base.objects.iter().any(|o| o.animation.is_some())
        && scene.objects.iter().all(|o| o.animation.is_none());
    if stopped && let Some(objects) = doc.get_mut("object").and_then(Item::as_array_of_tables_mut) {
        for o in objects.iter_mut() {
            o.remove("animation");
        }
    }
    Ok(doc.to_string())
}

fn write_light(
    doc: &mut DocumentMut,
    scene: &Scene,
    written: impl Fn(Vec3) -> Vec3,
) -> Result<(), String> {
    let light = doc["light"].or_insert(Item::Table(Table::new()));
    let light = light
        .as_table_mut()
        .ok_or("the scene file's `light` is not a table")?;
    let (kind, values): (&str, Vec<(&str, Value)>) = match scene.light {
        Light::Directional {
            direction,
            irradiance,
        } => (
            "directional",
            vec![
                ("direction", vec3(written(direction))),
                ("irradiance", vec3(irradiance)),
            ],
        ),
        Light::Spot {
            position,
            direction,
            cone_angle_deg,
            intensity,
        } => (
            "spot",
            vec![
                ("position", vec3(position)),
                ("direction", vec3(written(direction))),
                ("cone_angle", float(cone_angle_deg)),
                ("intensity", vec3(intensity)),
            ],
        ),
    };
    let stale: Vec<String> = light
        .iter()
        .map(|(k, _)| k.to_string())
        .filter(|k| k != "type" && !values.iter().any(|(v, _)| v == k))
        .collect();
    for k in stale {
        light.remove(&k);
    }
    set(light, "type", Value::from(kind));
    for (k, v) in values {
        set(light, k, v);
    }
    Ok(())
}

fn write_medium(doc: &mut DocumentMut, scene: &Scene) -> Result<(), String> {
    let medium = doc["medium"].or_insert(Item::Table(Table::new()));
    let medium = medium
        .as_table_mut()
        .ok_or("the scene file's `medium` is not a table")?;
    set(medium, "scattering", vec3(scene.medium.scattering));
    set(medium, "absorption", vec3(scene.medium.absorption));
    // Another phase function is not a live value: its entry stays as written.
    if let PhaseFunction::HenyeyGreenstein { g } = scene.medium.phase {
        let mut phase = InlineTable::new();
        phase.insert("type", "hg".into());
        phase.insert("g", float(g));
        set(medium, "phase", Value::InlineTable(phase));
    }
    Ok(())
}

fn write_water(doc: &mut DocumentMut, base: &Scene, scene: &Scene) -> Result<(), String> {
    let water = doc["water"]
        .as_table_mut()
        .ok_or("the scene file has no `[water]` table")?;
    if scene.water.ior != base.water.ior {
        let ior = match scene.water.has_dispersion() {
            true => vec3(scene.water.ior),
            false => float(scene.water.ior.y),
        };
        set(water, "ior", ior);
    }
    if let (SurfaceKind::Fft(ocean), SurfaceKind::Fft(was)) =
        (&scene.water.surface, &base.water.surface)
    {
        if ocean.wind_speed != was.wind_speed {
            set(water, "wind_speed", float(ocean.wind_speed));
        }
        if ocean.wind_direction_deg != was.wind_direction_deg {
            set(water, "wind_direction", float(ocean.wind_direction_deg));
        }
        if ocean.choppiness != was.choppiness {
            set(water, "choppiness", float(ocean.choppiness));
        }
    }
    Ok(())
}

fn write_render(doc: &mut DocumentMut, base: &Scene, scene: &Scene) -> Result<(), String> {
    // The viewer's `[render]` toggles.
    let render = doc["render"].or_insert(Item::Table(Table::new()));
    let render = render
        .as_table_mut()
        .ok_or("the scene file's `render` is not a table")?;
    let (r, was) = (&scene.render, &base.render);
    if r.bounce != was.bounce {
        set(render, "bounce", Value::from(r.bounce));
    }
    if r.reflected != was.reflected {
        set(render, "reflected", Value::from(r.reflected));
    }
    if r.denoise != was.denoise {
        set(render, "denoise", Value::from(r.denoise));
    }
    if r.caustics_map != was.caustics_map {
        set(
            render,
            "caustics_map",
            Value::from(i64::from(r.caustics_map)),
        );
    }
    if r.max_tessellation != was.max_tessellation {
        set(
            render,
            "max_tessellation",
            Value::from(i64::from(r.max_tessellation)),
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::scene::{DEFAULT_SCENE_TOML, parse};

    fn changed(scene: &Scene) -> LiveControls {
        let mut c = LiveControls::of(scene);
        c.light_azimuth_deg += 40.0;
        c.light_elevation_deg = 33.3;
        c.light_power *= 0.7;
        c.scattering = Vec3::new(0.31, 0.2, 0.05);
        c.absorption *= 2.0;
        c.phase_g = c.phase_g.map(|_| 0.45);
        c.ior = 1.341;
        c.dispersion = !c.dispersion;
        if let Some(w) = &mut c.wind {
            *w = Wind {
                speed: 6.5,
                direction_deg: -20.0,
                choppiness: 0.35,
            };
        }
        c.animation = false;
        c
    }

    /// The written file parses to the applied scene's live values bit for bit, keeps every
    /// other table and its comments, and its controls read back as set.
    fn round_trip(text: &str) {
        let base = parse(text, Path::new("."), "test").expect("the scene parses");
        let controls = changed(&base);
        let applied = controls.apply(&base).expect("the controls apply");
        let written = write_live_values(text, &base, &applied, Some(&controls))
            .expect("the scene is written");
        let back = parse(&written, Path::new("."), "written").unwrap_or_else(|e| {
            panic!("the written scene does not parse: {e}\n{written}");
        });
        assert_eq!(back.light, applied.light);
        assert_eq!(back.medium, applied.medium);
        assert_eq!(back.water.ior, applied.water.ior);
        assert_eq!(
            format!("{:?}", back.water.surface),
            format!("{:?}", applied.water.surface)
        );
        assert!(back.objects.iter().all(|o| o.animation.is_none()));
        assert_eq!(back.objects.len(), base.objects.len());
        assert_eq!(back.camera_presets, base.camera_presets);
        // The angles read back from the direction make it again to a rounding.
        let again = LiveControls::of(&back).light_direction();
        assert!(
            (again - controls.light_direction()).length() < 1e-5,
            "{again}"
        );
        assert_eq!(LiveControls::of(&back).dispersion, controls.dispersion);
        for line in text.lines().filter(|l| l.starts_with('#')) {
            assert!(written.contains(line), "the comment `{line}` was dropped");
        }
    }

    #[test]
    fn the_default_scene_saved_with_live_values_reads_back_as_applied() {
        round_trip(DEFAULT_SCENE_TOML);
        let base = Scene::builtin_default();
        let on = LiveControls {
            dispersion: true,
            ..LiveControls::of(&base)
        };
        let ior = on.apply(&base).unwrap().water.ior;
        let spread = ior - Vec3::splat(ior.y);
        assert!(
            (spread - WATER_DISPERSION).abs().max_element() < 1e-6,
            "{spread}"
        );
    }

    #[test]
    fn a_spot_scene_keeps_its_position_and_cone() {
        let text = DEFAULT_SCENE_TOML
            .replace(
                "type = \"directional\"\ndirection = [-0.3018, -0.7660, 0.5676]",
                "type = \"spot\"\nposition = [1.0, 4.0, -0.5]\ndirection = [0.1, -1.0, 0.05]\n\
                 cone_angle = 25.0",
            )
            .replace(
                "irradiance = [1000.0, 960.0, 900.0]",
                "intensity = [500.0, 480.0, 450.0]",
            );
        assert_ne!(text, DEFAULT_SCENE_TOML, "the default scene's light moved");
        round_trip(&text);
        let base = parse(&text, Path::new("."), "spot").unwrap();
        let Light::Spot {
            position,
            cone_angle_deg,
            ..
        } = changed(&base).apply(&base).unwrap().light
        else {
            panic!("the spot became another light");
        };
        assert_eq!(
            (position, cone_angle_deg),
            (Vec3::new(1.0, 4.0, -0.5), 25.0)
        );
    }

    #[test]
    fn out_of_range_controls_are_refused() {
        let base = Scene::builtin_default();
        let c = LiveControls::of(&base);
        for bad in [
            LiveControls {
                light_elevation_deg: 95.0,
                ..c
            },
            LiveControls {
                scattering: Vec3::new(-1.0, 0.0, 0.0),
                ..c
            },
            LiveControls {
                phase_g: Some(1.0),
                ..c
            },
            LiveControls { ior: 0.9, ..c },
            LiveControls {
                wind: Some(Wind {
                    speed: 0.0,
                    direction_deg: 0.0,
                    choppiness: 1.0,
                }),
                ..c
            },
        ] {
            assert!(bad.apply(&base).is_err(), "{bad:?}");
        }
        // The controls as read apply to the same light, to the parser's normalisation.
        let same = c.apply(&base).unwrap();
        let (Light::Directional { direction: a, .. }, Light::Directional { direction: b, .. }) =
            (same.light, base.light)
        else {
            panic!("the default light is the sun");
        };
        assert!((a - b).length() < 1e-5, "{a} against {b}");
    }
}
