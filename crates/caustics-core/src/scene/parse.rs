//! The TOML scene-file parser: text in, validated [`Scene`] out.
//!
//! Input: the file text, the folder relative paths are resolved against and a label for
//! messages. Output: a [`Scene`] whose numbers are finite and in range, whose directions are
//! normalised and whose meshes are loaded, or the first [`SceneError`] found. The format is
//! documented key by key in docs/scene-format.md; the known-key lists below are its source
//! of truth for which keys exist.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use glam::{Vec2, Vec3};
use toml::Table;

use super::error::SceneError;
use super::model::*;
use super::primitives;
use super::reader::{TableReader, show_vec3, suggest};
use crate::medium::Medium;
use crate::mesh::Mesh;
use crate::phase::PhaseFunction;

const TOP_KEYS: &[&str] = &[
    "camera",
    "light",
    "water",
    "medium",
    "object",
    "render",
    "environment",
];
const CAMERA_KEYS: &[&str] = &["position", "look_at", "fov_y", "presets"];
const PRESET_KEYS: &[&str] = &["position", "look_at", "fov_y", "bounce", "max_tessellation"];
const DIRECTIONAL_KEYS: &[&str] = &["type", "direction", "irradiance"];
const SPOT_KEYS: &[&str] = &["type", "position", "direction", "cone_angle", "intensity"];
const WATER_COMMON_KEYS: &[&str] = &[
    "height",
    "center",
    "size",
    "resolution",
    "ior",
    "surface",
    "time",
    "ripple",
];
const RIPPLE_KEYS: &[&str] = &["position", "time", "amplitude", "radius"];
const WAVES_KEYS: &[&str] = &["waves"];
const FFT_KEYS: &[&str] = &[
    "wind_speed",
    "wind_direction",
    "seed",
    "choppiness",
    "spectrum",
    "tile_size",
    "amplitude",
    "gamma",
    "fetch",
];
const MESH_SURFACE_KEYS: &[&str] = &["path"];
const WAVE_KEYS: &[&str] = &["amplitude", "wavelength", "direction", "phase", "steepness"];
const MEDIUM_KEYS: &[&str] = &["scattering", "absorption", "phase"];
const OBJECT_KEYS: &[&str] = &[
    "mesh",
    "translation",
    "rotation",
    "scale",
    "albedo",
    "animation",
    "segments",
    "resolution",
    "seed",
];
const ANIMATION_KEYS: &[&str] = &["spin_axis", "spin_deg_per_s", "bob_amplitude", "bob_period"];
const RENDER_KEYS: &[&str] = &[
    "width",
    "height",
    "caustics_map",
    "max_tessellation",
    "bounce",
    "reflected",
    "denoise",
    "photons",
    "kernel_radius",
    "seed",
    "exposure",
];
const ENVIRONMENT_KEYS: &[&str] = &["sky_horizon", "sky_zenith", "lights_scene"];
const SURFACES: &[&str] = &["flat", "waves", "fft", "mesh"];
const PRIMITIVES: &[&str] = &["plane", "box", "sphere", "terrain"];
const PHASES: &[&str] = &["isotropic", "hg", "schlick", "rayleigh", "cornette-shanks"];

/// Albedo of built-in primitives when the scene file gives none.
pub const DEFAULT_ALBEDO: Vec3 = Vec3::splat(0.8);
/// Latitude bands of a `sphere` object unless `segments` says otherwise.
pub const DEFAULT_SPHERE_SEGMENTS: u32 = 16;
/// Vertices per side of a `terrain` object unless `resolution` says otherwise.
pub const DEFAULT_TERRAIN_RESOLUTION: u32 = 32;

/// Parses scene-file text; see the module header. `base_dir` is the folder mesh paths are
/// relative to and `file_label` names the file in messages.
pub fn parse(text: &str, base_dir: &Path, file_label: &str) -> Result<Scene, SceneError> {
    let root: Table = text.parse().map_err(|e: toml::de::Error| {
        let (line, column) = e.span().map_or((1, 1), |s| line_col(text, s.start));
        SceneError::Syntax {
            file: file_label.to_owned(),
            line,
            column,
            message: e.message().trim().to_owned(),
        }
    })?;
    Parser {
        file: file_label,
        base_dir,
        meshes: HashMap::new(),
    }
    .scene(&root)
}

/// 1-based line and column (in characters) of byte offset `offset` in `text`.
pub(super) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    (line, before[line_start..].chars().count() + 1)
}

struct Parser<'a> {
    file: &'a str,
    base_dir: &'a Path,
    /// Loaded meshes by primitive key or resolved path, so repeated objects share one mesh.
    meshes: HashMap<String, Vec<ObjectPart>>,
}

impl<'a> Parser<'a> {
    fn reader<'t>(&self, path: &'t str, table: &'t Table) -> TableReader<'t>
    where
        'a: 't,
    {
        TableReader::new(self.file, path, table)
    }

    fn required_table<'t>(
        &self,
        root: &TableReader<'t>,
        key: &str,
    ) -> Result<&'t Table, SceneError> {
        root.table_opt(key)?.ok_or_else(|| SceneError::MissingKey {
            file: self.file.to_owned(),
            key: format!("[{key}]"),
            what: "table",
        })
    }

    fn scene(&mut self, root: &Table) -> Result<Scene, SceneError> {
        let r = self.reader("", root);
        r.check_keys(TOP_KEYS)?;
        let (camera, camera_presets, preset_render) =
            self.camera(self.required_table(&r, "camera")?)?;
        let light = self.light(self.required_table(&r, "light")?)?;
        let water = self.water(self.required_table(&r, "water")?)?;
        let medium = match r.table_opt("medium")? {
            Some(t) => self.medium(t)?,
            None => Medium::VACUUM,
        };
        let objects = r
            .tables("object")?
            .into_iter()
            .enumerate()
            .map(|(i, t)| self.object(i, t))
            .collect::<Result<Vec<_>, _>>()?;
        let render = match r.table_opt("render")? {
            Some(t) => self.render(t)?,
            None => RenderSettings::default(),
        };
        let environment = match r.table_opt("environment")? {
            Some(t) => self.environment(t)?,
            None => Environment::default(),
        };
        Ok(Scene {
            camera,
            camera_presets,
            preset_render,
            light,
            water,
            medium,
            objects,
            render,
            environment,
            source: None,
        })
    }

    #[allow(clippy::type_complexity)]
    fn camera(
        &self,
        t: &Table,
    ) -> Result<(Camera, Vec<(String, Camera)>, Vec<(String, PresetRender)>), SceneError> {
        let r = self.reader("camera", t);
        if let Some(file) = r.str_opt("from")? {
            // The cameras of a glTF file: the first (or the one named `name`) is [camera],
            // every one is a preset under its node's name.
            r.check_keys(&["from", "name"])?;
            let content = super::gltf::load_gltf_content(&self.base_dir.join(file))?;
            let Some(first) = content.cameras.first() else {
                return Err(r.invalid(
                    "from",
                    format!(
                        "camera.from = \"{file}\": the file has no usable camera (a perspective camera, not looking straight up or down){}",
                        if content.unusable.is_empty() { String::new() } else { format!("; {}", content.unusable.join("; ")) }
                    ),
                ));
            };
            let main = match r.str_opt("name")? {
                None => first.1,
                Some(want) => content
                    .cameras
                    .iter()
                    .find(|(n, _)| n == want)
                    .map(|(_, c)| *c)
                    .ok_or_else(|| {
                        r.invalid(
                            "name",
                            format!(
                                "camera.name = \"{want}\": the file's cameras are {}",
                                content
                                    .cameras
                                    .iter()
                                    .map(|(n, _)| n.as_str())
                                    .collect::<Vec<_>>()
                                    .join(", ")
                            ),
                        )
                    })?,
            };
            let presets = content
                .cameras
                .iter()
                .filter(|(n, _)| n != "default" && n != "all")
                .cloned()
                .collect();
            return Ok((main, presets, Vec::new()));
        }
        r.check_keys(CAMERA_KEYS)?;
        let camera = self.camera_fields(&r, 45.0)?;
        let mut presets = Vec::new();
        let mut renders = Vec::new();
        if let Some(p) = r.table_opt("presets")? {
            for (name, value) in p {
                let path = format!("camera.presets.{name}");
                let toml::Value::Table(pt) = value else {
                    return Err(SceneError::Type {
                        file: self.file.to_owned(),
                        key: path,
                        expected: "a table ([camera.presets.NAME])".to_owned(),
                        found: format!("a {}", value.type_str()),
                    });
                };
                let pr = self.reader(&path, pt);
                if name == "default" {
                    return Err(SceneError::Invalid {
                        file: self.file.to_owned(),
                        key: path.clone(),
                        message: format!(
                            "{path}: the name `default` is reserved for [camera] itself; pick another name"
                        ),
                    });
                }
                pr.check_keys(PRESET_KEYS)?;
                // A preset without fov_y keeps the main camera's field of view.
                presets.push((name.clone(), self.camera_fields(&pr, camera.fov_y_deg)?));
                // The `[render]` settings it is shown with, where it changes them.
                let render = PresetRender {
                    bounce: pt
                        .contains_key("bounce")
                        .then(|| pr.bool_or("bounce", false))
                        .transpose()?,
                    max_tessellation: pt
                        .contains_key("max_tessellation")
                        .then(|| pr.u32_in("max_tessellation", 1, 64, 1))
                        .transpose()?,
                };
                if render != PresetRender::default() {
                    renders.push((name.clone(), render));
                }
            }
        }
        Ok((camera, presets, renders))
    }

    fn camera_fields(&self, r: &TableReader, default_fov: f32) -> Result<Camera, SceneError> {
        let position = r.vec3_req("position")?;
        let look_at = r.vec3_req("look_at")?;
        let fov_y_deg = r.open_range("fov_y", r.f32_or("fov_y", default_fov)?, 0.0, 180.0)?;
        let Some(view) = (look_at - position).try_normalize() else {
            return Err(r.invalid(
                "look_at",
                format!(
                    "{} equals position {}: the camera needs a view direction",
                    r.key_path("look_at"),
                    show_vec3(position)
                ),
            ));
        };
        // The camera's up vector is +Y; a view along it leaves the image orientation undefined.
        if view.y.abs() > 0.9999 {
            return Err(r.invalid(
                "look_at",
                format!(
                    "{}: the camera looks straight up or down, which leaves its orientation undefined (up is +Y); move look_at slightly sideways",
                    r.key_path("look_at")
                ),
            ));
        }
        Ok(Camera {
            position,
            look_at,
            fov_y_deg,
        })
    }

    fn light(&self, t: &Table) -> Result<Light, SceneError> {
        let r = self.reader("light", t);
        if let Some(file) = r.str_opt("from")? {
            // The light of a glTF file (KHR_lights_punctual): the one named `name`, or the
            // file's only usable one.
            r.check_keys(&["from", "name"])?;
            let content = super::gltf::load_gltf_content(&self.base_dir.join(file))?;
            let name = r.str_opt("name")?;
            let found: Vec<&(String, Light)> = content
                .lights
                .iter()
                .filter(|(n, _)| name.is_none_or(|want| want == n))
                .collect();
            return match found.as_slice() {
                [(_, light)] => Ok(*light),
                [] => Err(r.invalid(
                    "from",
                    format!(
                        "light.from = \"{file}\": the file has no usable light{} (a KHR_lights_punctual directional or spot light){}{}",
                        name.map(|n| format!(" `{n}`")).unwrap_or_default(),
                        if content.unusable.is_empty() { String::new() } else { format!("; {}", content.unusable.join("; ")) },
                        if content.lights.is_empty() { String::new() } else {
                            format!("; its usable lights: {}", content.lights.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>().join(", "))
                        }
                    ),
                )),
                many => Err(r.invalid(
                    "from",
                    format!(
                        "light.from = \"{file}\" has {} lights ({}): pick one with light.name",
                        many.len(),
                        many.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>().join(", ")
                    ),
                )),
            };
        }
        let kind = r.str_opt("type")?.unwrap_or("directional");
        match kind {
            "directional" => {
                r.check_keys(DIRECTIONAL_KEYS)?;
                let direction = r.direction("direction", r.vec3_req("direction")?)?;
                let irradiance =
                    r.vec3_non_negative("irradiance", r.splat3_or("irradiance", Vec3::ONE)?)?;
                Ok(Light::Directional {
                    direction,
                    irradiance,
                })
            }
            "spot" => {
                r.check_keys(SPOT_KEYS)?;
                let position = r.vec3_req("position")?;
                let direction = r.direction("direction", r.vec3_req("direction")?)?;
                let cone_angle_deg = r
                    .f32_opt("cone_angle")?
                    .ok_or_else(|| r.missing("cone_angle"))?;
                if !(cone_angle_deg > 0.0 && cone_angle_deg <= 90.0) {
                    return Err(r.invalid(
                        "cone_angle",
                        format!(
                            "light.cone_angle = {cone_angle_deg} is out of range: use a half angle in degrees greater than 0 and at most 90"
                        ),
                    ));
                }
                let intensity =
                    r.vec3_non_negative("intensity", r.splat3_or("intensity", Vec3::ONE)?)?;
                Ok(Light::Spot {
                    position,
                    direction,
                    cone_angle_deg,
                    intensity,
                })
            }
            other => Err(self.bad_choice(&r, "type", other, &["directional", "spot"])),
        }
    }

    /// An Invalid error for a string that is not one of `choices`, with the nearest one.
    fn bad_choice(&self, r: &TableReader, key: &str, value: &str, choices: &[&str]) -> SceneError {
        let list = choices
            .iter()
            .map(|c| format!("\"{c}\""))
            .collect::<Vec<_>>()
            .join(", ");
        let hint = suggest(value, choices)
            .map_or_else(String::new, |s| format!(" (did you mean \"{s}\"?)"));
        r.invalid(
            key,
            format!(
                "{} = \"{value}\" is not one of {list}{hint}",
                r.key_path(key)
            ),
        )
    }

    fn water(&mut self, t: &Table) -> Result<Water, SceneError> {
        let r = self.reader("water", t);
        let surface_name = r.str_opt("surface")?.unwrap_or("flat");
        let specific: &[&str] = match surface_name {
            "flat" => &[],
            "waves" => WAVES_KEYS,
            "fft" => FFT_KEYS,
            "mesh" => MESH_SURFACE_KEYS,
            other => return Err(self.bad_choice(&r, "surface", other, SURFACES)),
        };
        // A key of another surface kind gets a targeted message instead of "unknown key".
        for key in t.keys() {
            if WATER_COMMON_KEYS.contains(&key.as_str()) || specific.contains(&key.as_str()) {
                continue;
            }
            let owner = [
                ("waves", WAVES_KEYS),
                ("fft", FFT_KEYS),
                ("mesh", MESH_SURFACE_KEYS),
            ]
            .into_iter()
            .find(|(_, keys)| keys.contains(&key.as_str()));
            if let Some((owner, _)) = owner {
                return Err(r.invalid(
                    key,
                    format!(
                        "water.{key} applies only to surface = \"{owner}\", but surface = \"{surface_name}\"; change surface or remove the key"
                    ),
                ));
            }
            let known: Vec<&str> = WATER_COMMON_KEYS.iter().chain(specific).copied().collect();
            r.check_keys(&known)?;
        }

        let height = r.f32_or("height", 0.0)?;
        let center = r.vec2_or("center", Vec2::ZERO)?;
        let size = r.vec2_or("size", Vec2::splat(10.0))?;
        if size.min_element() <= 0.0 {
            return Err(r.invalid(
                "size",
                format!(
                    "water.size = [{}, {}] must have both sides greater than 0 (metres)",
                    size.x, size.y
                ),
            ));
        }
        let resolution = r.u32_in("resolution", 2, 1024, 128)?;
        let ior = r.splat3_or("ior", Vec3::splat(1.33))?;
        if ior.min_element() < 1.0 || ior.max_element() > 3.0 {
            return Err(r.invalid(
                "ior",
                format!(
                    "water.ior = {} is out of range: use values from 1 to 3 (water is about 1.33)",
                    show_vec3(ior)
                ),
            ));
        }
        let time = r.f32_or("time", 0.0)?;
        let surface = match surface_name {
            "waves" => SurfaceKind::Waves(self.waves(&r)?),
            "fft" => SurfaceKind::Fft(self.fft(&r, size)?),
            "mesh" => {
                let rel = r.str_req("path")?;
                let path = self.base_dir.join(rel);
                let parts = super::gltf::load_gltf(&path)?;
                let mesh =
                    super::gltf::merge_parts(&format!("water:{rel}"), &parts).map_err(|e| {
                        SceneError::Gltf {
                            path: path.clone(),
                            message: e.to_string(),
                        }
                    })?;
                SurfaceKind::Mesh {
                    path,
                    mesh: Arc::new(mesh),
                }
            }
            _ => SurfaceKind::Flat,
        };
        let ripples = self.ripples(&r, size, resolution)?;
        if !ripples.is_empty() && matches!(surface, SurfaceKind::Mesh { .. }) {
            return Err(r.invalid(
                "ripple",
                "[[water.ripple]] needs a generated surface (flat, waves or fft): a mesh \
                 surface has no grid for the ripples to spread over"
                    .to_string(),
            ));
        }
        Ok(Water {
            height,
            center,
            size,
            resolution,
            ior,
            surface,
            time,
            ripples,
        })
    }

    fn ripples(
        &self,
        water: &TableReader,
        size: Vec2,
        resolution: u32,
    ) -> Result<Vec<Ripple>, SceneError> {
        let cell = (size / (resolution.max(2) - 1) as f32).max_element();
        let mut ripples = Vec::new();
        for (i, t) in water.tables("ripple")?.into_iter().enumerate() {
            let path = format!("water.ripple[{i}]");
            let r = self.reader(&path, t);
            r.check_keys(RIPPLE_KEYS)?;
            if !r.has("position") {
                return Err(r.missing("position"));
            }
            let position = r.vec2_or("position", Vec2::ZERO)?;
            let time = r.non_negative("time", r.f32_or("time", 0.0)?)?;
            let amplitude = r
                .f32_opt("amplitude")?
                .ok_or_else(|| r.missing("amplitude"))?;
            if amplitude.is_nan() || amplitude.abs() > 1.0 {
                return Err(r.invalid(
                    "amplitude",
                    format!(
                        "{path}.amplitude = {amplitude} must be within -1 and 1 (metres; a \
                         drop is a few millimetres to centimetres)"
                    ),
                ));
            }
            // At least two grid cells wide, so the grid resolves the bump.
            let radius = r.positive("radius", r.f32_or("radius", 2.0 * cell)?)?;
            if radius < cell {
                return Err(r.invalid(
                    "radius",
                    format!(
                        "{path}.radius = {radius} m is narrower than the water grid's cell \
                         ({cell} m): widen it or raise water.resolution"
                    ),
                ));
            }
            ripples.push(Ripple {
                position,
                time,
                amplitude,
                radius,
            });
        }
        Ok(ripples)
    }

    fn waves(&self, water: &TableReader) -> Result<Vec<Wave>, SceneError> {
        let tables = water.tables("waves")?;
        if tables.is_empty() {
            return Err(SceneError::MissingKey {
                file: self.file.to_owned(),
                key: "[[water.waves]]".to_owned(),
                what: "table (surface = \"waves\" needs at least one)",
            });
        }
        let mut waves = Vec::with_capacity(tables.len());
        for (i, t) in tables.into_iter().enumerate() {
            let path = format!("water.waves[{i}]");
            let r = self.reader(&path, t);
            r.check_keys(WAVE_KEYS)?;
            let amplitude = r.non_negative(
                "amplitude",
                r.f32_opt("amplitude")?
                    .ok_or_else(|| r.missing("amplitude"))?,
            )?;
            let wavelength = r.positive(
                "wavelength",
                r.f32_opt("wavelength")?
                    .ok_or_else(|| r.missing("wavelength"))?,
            )?;
            let direction_deg = r.f32_or("direction", 0.0)?;
            let phase = r.f32_or("phase", 0.0)?;
            let steepness = r.in_range("steepness", r.f32_or("steepness", 0.0)?, 0.0, 1.0)?;
            waves.push(Wave {
                amplitude,
                wavelength,
                direction_deg,
                phase,
                steepness,
            });
        }
        Ok(waves)
    }

    fn fft(&self, r: &TableReader, size: Vec2) -> Result<FftOcean, SceneError> {
        let wind_speed = r.positive("wind_speed", r.f32_or("wind_speed", 4.0)?)?;
        let wind_direction_deg = r.f32_or("wind_direction", 0.0)?;
        let seed = r.u64_or("seed", 0, 1)?;
        let choppiness = r.non_negative("choppiness", r.f32_or("choppiness", 1.0)?)?;
        let spectrum = match r.str_opt("spectrum")?.unwrap_or("phillips") {
            "phillips" => {
                for key in ["gamma", "fetch"] {
                    if r.has(key) {
                        return Err(r.invalid(
                            key,
                            format!("water.{key} applies only to spectrum = \"jonswap\"; set spectrum = \"jonswap\" or remove it"),
                        ));
                    }
                }
                Spectrum::Phillips
            }
            "jonswap" => Spectrum::Jonswap {
                gamma: r.in_range("gamma", r.f32_or("gamma", 3.3)?, 1.0, 10.0)?,
                fetch: r.positive("fetch", r.f32_or("fetch", 100_000.0)?)?,
            },
            other => return Err(self.bad_choice(r, "spectrum", other, &["phillips", "jonswap"])),
        };
        let tile_size = r.positive("tile_size", r.f32_or("tile_size", size.max_element())?)?;
        let amplitude_scale = r.non_negative("amplitude", r.f32_or("amplitude", 1.0)?)?;
        Ok(FftOcean {
            wind_speed,
            wind_direction_deg,
            seed,
            choppiness,
            spectrum,
            tile_size,
            amplitude_scale,
        })
    }

    fn medium(&self, t: &Table) -> Result<Medium, SceneError> {
        let r = self.reader("medium", t);
        r.check_keys(MEDIUM_KEYS)?;
        let scattering =
            r.vec3_non_negative("scattering", r.splat3_or("scattering", Vec3::ZERO)?)?;
        let absorption =
            r.vec3_non_negative("absorption", r.splat3_or("absorption", Vec3::ZERO)?)?;
        let phase = match r.get("phase") {
            None => PhaseFunction::Isotropic,
            // Parameterless phase functions may be written as a bare string.
            Some(toml::Value::String(s)) => match s.as_str() {
                "isotropic" => PhaseFunction::Isotropic,
                "rayleigh" => PhaseFunction::Rayleigh,
                "hg" | "schlick" | "cornette-shanks" => {
                    return Err(r.invalid(
                        "phase",
                        format!("medium.phase = \"{s}\" needs a parameter: write phase = {{ type = \"{s}\", {} = 0.7 }}", if s == "schlick" { "k" } else { "g" }),
                    ));
                }
                other => return Err(self.bad_choice(&r, "phase", other, PHASES)),
            },
            Some(toml::Value::Table(pt)) => self.phase(pt)?,
            Some(v) => {
                return Err(r.type_error(
                    "phase",
                    "a table such as { type = \"hg\", g = 0.7 } or a string",
                    v,
                ));
            }
        };
        Ok(Medium {
            scattering,
            absorption,
            phase,
        })
    }

    fn phase(&self, t: &Table) -> Result<PhaseFunction, SceneError> {
        let r = self.reader("medium.phase", t);
        let kind = r.str_opt("type")?.ok_or_else(|| r.missing("type"))?;
        let param = |key: &str| -> Result<f32, SceneError> {
            let v = r.f32_opt(key)?.ok_or_else(|| r.missing(key))?;
            r.open_range(key, v, -1.0, 1.0)
        };
        match kind {
            "isotropic" | "rayleigh" => {
                r.check_keys(&["type"])?;
                Ok(if kind == "rayleigh" {
                    PhaseFunction::Rayleigh
                } else {
                    PhaseFunction::Isotropic
                })
            }
            "hg" => {
                r.check_keys(&["type", "g"])?;
                Ok(PhaseFunction::HenyeyGreenstein { g: param("g")? })
            }
            "cornette-shanks" => {
                r.check_keys(&["type", "g"])?;
                Ok(PhaseFunction::CornetteShanks { g: param("g")? })
            }
            "schlick" => {
                r.check_keys(&["type", "k"])?;
                Ok(PhaseFunction::Schlick { k: param("k")? })
            }
            other => Err(self.bad_choice(&r, "type", other, PHASES)),
        }
    }

    fn object(&mut self, index: usize, t: &Table) -> Result<Object, SceneError> {
        let path = format!("object[{index}]");
        let r = TableReader::new(self.file, &path, t);
        r.check_keys(OBJECT_KEYS)?;
        let source = r.str_req("mesh")?.to_owned();
        let only_for = |key: &str, kind: &str| -> Result<(), SceneError> {
            if r.has(key) && source != kind {
                return Err(r.invalid(
                    key,
                    format!(
                        "{} applies only to mesh = \"{kind}\", but mesh = \"{source}\"; remove it",
                        r.key_path(key)
                    ),
                ));
            }
            Ok(())
        };
        only_for("segments", "sphere")?;
        only_for("resolution", "terrain")?;
        only_for("seed", "terrain")?;

        let parts = match source.as_str() {
            "plane" => self.cached("plane".to_owned(), primitives::plane),
            "box" => self.cached("box".to_owned(), primitives::cube),
            "sphere" => {
                let s = r.u32_in("segments", 3, 256, DEFAULT_SPHERE_SEGMENTS)?;
                self.cached(format!("sphere:{s}"), || primitives::sphere(s))
            }
            "terrain" => {
                let n = r.u32_in("resolution", 2, 1024, DEFAULT_TERRAIN_RESOLUTION)?;
                let seed = r.u64_or("seed", 0, 1)?;
                self.cached(format!("terrain:{n}:{seed}"), || {
                    primitives::terrain(n, seed)
                })
            }
            file => {
                let lower = file.to_lowercase();
                if !(lower.ends_with(".gltf") || lower.ends_with(".glb")) {
                    let hint = suggest(file, PRIMITIVES)
                        .map_or_else(String::new, |s| format!(" (did you mean \"{s}\"?)"));
                    return Err(r.invalid(
                        "mesh",
                        format!(
                            "{}.mesh = \"{file}\" is neither a built-in mesh (\"plane\", \"box\", \"sphere\", \"terrain\") nor a .gltf/.glb file{hint}",
                            path
                        ),
                    ));
                }
                let full = self.base_dir.join(file);
                let key = format!("file:{}", full.display());
                match self.meshes.get(&key) {
                    Some(p) => p.clone(),
                    None => {
                        let p = super::gltf::load_gltf(&full)?;
                        self.meshes.insert(key, p.clone());
                        p
                    }
                }
            }
        };
        let parts = match r.splat3_opt("albedo")? {
            // An albedo in the scene file overrides the file's materials.
            Some(a) => {
                let a = r.vec3_unit_range("albedo", a)?;
                parts
                    .into_iter()
                    .map(|p| ObjectPart { albedo: a, ..p })
                    .collect()
            }
            None => parts,
        };
        let translation = r.vec3_or("translation", Vec3::ZERO)?;
        let rotation_deg = r.vec3_or("rotation", Vec3::ZERO)?;
        let scale = r.vec3_positive("scale", r.splat3_or("scale", Vec3::ONE)?)?;
        let animation = match r.table_opt("animation")? {
            None => None,
            Some(at) => Some(self.animation(&format!("{path}.animation"), at)?),
        };
        Ok(Object {
            source,
            parts,
            transform: Transform {
                translation,
                rotation_deg,
                scale,
            },
            animation,
        })
    }

    /// The parts of a built-in primitive, generated once per parse.
    fn cached(&mut self, key: String, make: impl FnOnce() -> Mesh) -> Vec<ObjectPart> {
        self.meshes
            .entry(key)
            .or_insert_with(|| {
                vec![ObjectPart {
                    mesh: Arc::new(make()),
                    local: glam::Affine3A::IDENTITY,
                    albedo: DEFAULT_ALBEDO,
                }]
            })
            .clone()
    }

    fn animation(&self, path: &str, t: &Table) -> Result<Animation, SceneError> {
        let r = self.reader(path, t);
        r.check_keys(ANIMATION_KEYS)?;
        let spin_axis = r.direction("spin_axis", r.vec3_or("spin_axis", Vec3::Y)?)?;
        let spin_deg_per_s = r.f32_or("spin_deg_per_s", 0.0)?;
        let bob_amplitude = r.non_negative("bob_amplitude", r.f32_or("bob_amplitude", 0.0)?)?;
        let bob_period = r.positive("bob_period", r.f32_or("bob_period", 1.0)?)?;
        Ok(Animation {
            spin_axis,
            spin_deg_per_s,
            bob_amplitude,
            bob_period,
        })
    }

    fn render(&self, t: &Table) -> Result<RenderSettings, SceneError> {
        let r = self.reader("render", t);
        r.check_keys(RENDER_KEYS)?;
        let d = RenderSettings::default();
        let caustics_map = match r.get("caustics_map") {
            None => d.caustics_map,
            Some(toml::Value::Integer(i))
                if (16..=4096).contains(i) && (*i as u32).is_power_of_two() =>
            {
                *i as u32
            }
            Some(toml::Value::Integer(i)) => {
                return Err(r.invalid(
                    "caustics_map",
                    format!("render.caustics_map = {i} is out of range: use a power of two from 16 to 4096"),
                ));
            }
            Some(v) => return Err(r.type_error("caustics_map", "an integer", v)),
        };
        Ok(RenderSettings {
            width: r.u32_in("width", 1, 16384, d.width)?,
            height: r.u32_in("height", 1, 16384, d.height)?,
            caustics_map,
            max_tessellation: r.u32_in("max_tessellation", 1, 64, d.max_tessellation)?,
            bounce: r.bool_or("bounce", d.bounce)?,
            reflected: r.bool_or("reflected", d.reflected)?,
            denoise: r.bool_or("denoise", d.denoise)?,
            photons: r.u64_or("photons", 1, d.photons)?,
            kernel_radius: r
                .non_negative("kernel_radius", r.f32_or("kernel_radius", d.kernel_radius)?)?,
            seed: r.u64_or("seed", 0, d.seed)?,
            exposure: r.f32_or("exposure", d.exposure)?,
        })
    }

    fn environment(&self, t: &Table) -> Result<Environment, SceneError> {
        let r = self.reader("environment", t);
        r.check_keys(ENVIRONMENT_KEYS)?;
        let d = Environment::default();
        Ok(Environment {
            sky_horizon: r
                .vec3_non_negative("sky_horizon", r.splat3_or("sky_horizon", d.sky_horizon)?)?,
            sky_zenith: r
                .vec3_non_negative("sky_zenith", r.splat3_or("sky_zenith", d.sky_zenith)?)?,
            lights_scene: r.bool_or("lights_scene", d.lights_scene)?,
        })
    }
}
