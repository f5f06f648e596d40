//! `auto` by measurement: the trace backend of [`TraceChoice::Auto`] and the underwater beams
//! of [`UnderwaterBeams::Auto`], chosen per device from a short self-benchmark of the frame
//! itself, cached per device and driver.
//!
//! - **Workload**: the built-in default scene, 960x540 with a 1024^2 caustics map on a GPU
//!   (96x54, 128^2 on a CPU device such as lavapipe), one warm-up and three timed frames per
//!   candidate, each candidate's median frame span from GPU timestamps (the host's wall clock
//!   where the device has none). Each usable GPU trace backend renders the default view
//!   (above the water), the caustics map rasterised; with the chosen backend the same view
//!   with the map traced; then the hulls and the gather render the view from below. The
//!   beams are compared by the frame's time, the map by its own passes' ("caustics map" and
//!   "caustics map copy"), whose difference is a small part of the frame.
//! - **Choice**: the fixed order's first usable candidate ([`caustics_trace::preferred_backends`];
//!   hulls where the device has their stages) unless another measured at least [`MARGIN`]
//!   times faster, so that run-to-run spread on a shared device never flips it.
//! - **Cache**: one line per device in `auto_tune.txt` under `CAUSTICS_CACHE_DIR`, else
//!   `$XDG_CACHE_HOME/caustics`, else `$HOME/.cache/caustics`, keyed by the device, its
//!   driver and this crate's version; written to a temporary file and renamed. A process
//!   measures at most once per device, and one with validation layers on (which slow the
//!   frame) measures but does not write the cache. `CAUSTICS_AUTO_TUNE=off` keeps the fixed order
//!   without measuring, `=refresh` measures again and rewrites the cache.
//! - **CPU devices** (lavapipe) keep the fixed order unless `CAUSTICS_AUTO_TUNE=measure` (or
//!   `refresh`): at the workload's size lavapipe's gather measured 1.6x faster than its
//!   hulls, at 320x180 slower (BENCHMARKS.md), since its costs grow with the pixels where
//!   the hulls' grow with the beams, and its timings follow the machine's load.
//! - **Invariants**: never fails: a candidate that cannot be made or run is left out, and
//!   when none ran the fixed order stands ([`TuneSource::Fixed`] says why).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use caustics_core::scene::Scene;
use caustics_gpu::{Context, DeviceKind, TraceBackend};
use caustics_raster::{BeamPass, MapMethod};
use caustics_trace::{TraceChoice, preferred_backends};

use crate::renderer::GpuRenderer;
use crate::settings::{CausticsMapMethod, GpuRenderSettings, UnderwaterBeams};

/// The environment variable that turns the measurement off (`off`) or forces it (`refresh`).
pub const AUTO_TUNE_VARIABLE: &str = "CAUSTICS_AUTO_TUNE";

/// The environment variable naming the cache's directory.
pub const CACHE_DIR_VARIABLE: &str = "CAUSTICS_CACHE_DIR";

/// How much faster than the fixed order's choice another candidate must measure to replace it.
pub const MARGIN: f64 = 1.3;

/// The cache file's name in its directory.
const CACHE_FILE: &str = "auto_tune.txt";

/// Bumped when the workload changes, so that older entries are measured again.
const WORKLOAD_VERSION: u32 = 2;

/// Where an [`AutoTune`] came from.
#[derive(Clone, Debug, PartialEq)]
pub enum TuneSource {
    /// Measured in this process; the cache it was written to, if any could be.
    Measured(Option<PathBuf>),
    /// Read from this cache file.
    Cached(PathBuf),
    /// Not measured: the fixed order, for the reason given.
    Fixed(String),
}

/// One candidate's median frame time.
#[derive(Clone, Debug, PartialEq)]
pub struct Timing<T> {
    pub candidate: T,
    pub median_ms: f64,
}

/// What `auto` resolves to on one device, and the measurement behind it.
#[derive(Clone, Debug, PartialEq)]
pub struct AutoTune {
    /// The trace backend of [`TraceChoice::Auto`]; `None` leaves it to the fixed order.
    pub trace: Option<TraceBackend>,
    /// The underwater beams of [`UnderwaterBeams::Auto`] (`Hulls` or `Gather`); `None`
    /// leaves them to the fixed rule (hulls where the device has their stages).
    pub underwater_beams: Option<UnderwaterBeams>,
    /// How [`CausticsMapMethod::Auto`] makes the caustics map; `None` rasterises it.
    pub caustics_map: Option<MapMethod>,
    /// Each usable GPU trace backend's frame above the water, in the fixed order.
    pub trace_timings: Vec<Timing<TraceBackend>>,
    /// The hulls' and the gather's frame from below, with the chosen backend.
    pub beam_timings: Vec<Timing<UnderwaterBeams>>,
    /// The caustics map's own passes, rasterised then traced, with the chosen backend.
    pub map_timings: Vec<Timing<MapMethod>>,
    pub source: TuneSource,
}

impl AutoTune {
    fn fixed(reason: impl Into<String>) -> Self {
        AutoTune {
            trace: None,
            underwater_beams: None,
            caustics_map: None,
            trace_timings: Vec::new(),
            beam_timings: Vec::new(),
            map_timings: Vec::new(),
            source: TuneSource::Fixed(reason.into()),
        }
    }

    /// The measurement in a few lines, for `caustics info`.
    pub fn describe(&self) -> Vec<String> {
        let list = |t: &[(String, f64)]| {
            t.iter()
                .map(|(n, ms)| format!("{n} {ms:.3} ms"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let traces: Vec<(String, f64)> = self
            .trace_timings
            .iter()
            .map(|t| (t.candidate.name().to_string(), t.median_ms))
            .collect();
        let beams: Vec<(String, f64)> = self
            .beam_timings
            .iter()
            .map(|t| (t.candidate.name().to_string(), t.median_ms))
            .collect();
        let maps: Vec<(String, f64)> = self
            .map_timings
            .iter()
            .map(|t| (t.candidate.name().to_string(), t.median_ms))
            .collect();
        let mut lines = vec![match &self.source {
            TuneSource::Measured(Some(p)) => {
                format!("measured now (cached in {})", p.display())
            }
            TuneSource::Measured(None) => {
                "measured now, not cached (validation on, or no cache directory could be written)"
                    .into()
            }
            TuneSource::Cached(p) => format!("from the cache {}", p.display()),
            TuneSource::Fixed(why) => format!("not measured: {why}"),
        }];
        if !traces.is_empty() {
            lines.push(format!("frame above, per trace backend: {}", list(&traces)));
        }
        if !beams.is_empty() {
            lines.push(format!("frame below, per beam path: {}", list(&beams)));
        }
        if !maps.is_empty() {
            lines.push(format!(
                "caustics map passes above, per method: {}",
                list(&maps)
            ));
        }
        lines
    }

    /// One cache line: `key<TAB>trace<TAB>beams<TAB>map<TAB>timings`.
    fn to_line(&self, key: &str) -> String {
        let timings: Vec<String> = self
            .trace_timings
            .iter()
            .map(|t| format!("trace:{}={}", t.candidate.name(), t.median_ms))
            .chain(
                self.beam_timings
                    .iter()
                    .map(|t| format!("beams:{}={}", t.candidate.name(), t.median_ms)),
            )
            .chain(
                self.map_timings
                    .iter()
                    .map(|t| format!("map:{}={}", t.candidate.name(), t.median_ms)),
            )
            .collect();
        format!(
            "{key}\t{}\t{}\t{}\t{}",
            self.trace.map_or("-", |b| b.name()),
            self.underwater_beams.map_or("-", |b| b.name()),
            self.caustics_map.map_or("-", |m| m.name()),
            timings.join(" ")
        )
    }

    /// The entry of `key` in a cache file's text, if it holds a well-formed one.
    fn from_cache(text: &str, key: &str, path: PathBuf) -> Option<AutoTune> {
        let line = text.lines().find(|l| l.split('\t').next() == Some(key))?;
        let fields: Vec<&str> = line.split('\t').collect();
        let [_, trace, beams, map, timings] = fields[..] else {
            return None;
        };
        let trace = match trace {
            "-" => None,
            t => Some(backend_named(t)?),
        };
        let underwater_beams = match beams {
            "-" => None,
            b => Some(beams_named(b)?),
        };
        let caustics_map = match map {
            "-" => None,
            m => Some(map_named(m)?),
        };
        let mut tune = AutoTune {
            trace,
            underwater_beams,
            caustics_map,
            trace_timings: Vec::new(),
            beam_timings: Vec::new(),
            map_timings: Vec::new(),
            source: TuneSource::Cached(path),
        };
        for item in timings.split_whitespace() {
            let (what, ms) = item.split_once('=')?;
            let median_ms: f64 = ms.parse().ok().filter(|v: &f64| v.is_finite())?;
            match what.split_once(':')? {
                ("trace", b) => tune.trace_timings.push(Timing {
                    candidate: backend_named(b)?,
                    median_ms,
                }),
                ("beams", b) => tune.beam_timings.push(Timing {
                    candidate: beams_named(b)?,
                    median_ms,
                }),
                ("map", m) => tune.map_timings.push(Timing {
                    candidate: map_named(m)?,
                    median_ms,
                }),
                _ => return None,
            }
        }
        Some(tune)
    }
}

fn backend_named(name: &str) -> Option<TraceBackend> {
    TraceBackend::ALL.into_iter().find(|b| b.name() == name)
}

fn map_named(name: &str) -> Option<MapMethod> {
    [MapMethod::Raster, MapMethod::Traced]
        .into_iter()
        .find(|m| m.name() == name)
}

fn beams_named(name: &str) -> Option<UnderwaterBeams> {
    [UnderwaterBeams::Hulls, UnderwaterBeams::Gather]
        .into_iter()
        .find(|b| b.name() == name)
}

/// The fixed order's candidate (the first timing) unless another is at least [`MARGIN`]
/// times faster; `None` when nothing was measured.
pub fn choose<T: Copy>(timings: &[Timing<T>]) -> Option<T> {
    let first = timings.first()?;
    let fastest = timings
        .iter()
        .min_by(|a, b| a.median_ms.total_cmp(&b.median_ms))?;
    Some(match fastest.median_ms * MARGIN <= first.median_ms {
        true => fastest.candidate,
        false => first.candidate,
    })
}

/// The cache key of `ctx`'s device: its name, ids, driver and this crate's version.
fn device_key(ctx: &Context) -> String {
    let d = ctx.device_info();
    format!(
        "{} [{:04x}:{:04x}] {} {} | caustics {} workload {WORKLOAD_VERSION}",
        d.name,
        d.vendor_id,
        d.device_id,
        d.driver_name,
        d.driver_version,
        env!("CARGO_PKG_VERSION")
    )
    .replace('\t', " ")
}

/// The cache file, from the environment.
fn cache_path() -> Option<PathBuf> {
    let var = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty());
    let dir = var(CACHE_DIR_VARIABLE)
        .map(PathBuf::from)
        .or_else(|| var("XDG_CACHE_HOME").map(|d| PathBuf::from(d).join("caustics")))
        .or_else(|| var("HOME").map(|d| PathBuf::from(d).join(".cache/caustics")))?;
    Some(dir.join(CACHE_FILE))
}

/// Rewrites the cache with `line` for `key`, keeping other devices' lines: to a temporary
/// file beside it, then renamed.
fn write_cache(path: &PathBuf, key: &str, line: &str) -> std::io::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let old = std::fs::read_to_string(path).unwrap_or_default();
    let mut text: String = old
        .lines()
        .filter(|l| l.split('\t').next() != Some(key))
        .map(|l| format!("{l}\n"))
        .collect();
    text.push_str(line);
    text.push('\n');
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path)
}

/// Every device this process has resolved, by key.
static RESOLVED: Mutex<Vec<(String, AutoTune)>> = Mutex::new(Vec::new());

/// What `auto` resolves to on `ctx`'s device: from this process's earlier answer, the cache,
/// or a measurement now (see the module header). Never fails.
pub fn for_device(ctx: &Arc<Context>) -> AutoTune {
    let mode = std::env::var(AUTO_TUNE_VARIABLE).unwrap_or_default();
    if mode == "off" {
        return AutoTune::fixed(format!("{AUTO_TUNE_VARIABLE}=off"));
    }
    if ctx.device_info().kind == DeviceKind::Cpu && mode != "measure" && mode != "refresh" {
        return AutoTune::fixed(format!(
            "a CPU device, whose frame costs grow unlike a GPU's with the size and whose \
             timings follow the machine's load; {AUTO_TUNE_VARIABLE}=measure measures it"
        ));
    }
    let key = device_key(ctx);
    // One measurement per device and process, even when several renderers start at once.
    let mut resolved = RESOLVED.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, t)) = resolved.iter().find(|(k, _)| *k == key) {
        return t.clone();
    }
    let path = cache_path();
    let cached = match (mode == "refresh", &path) {
        (false, Some(p)) => std::fs::read_to_string(p)
            .ok()
            .and_then(|text| AutoTune::from_cache(&text, &key, p.clone())),
        _ => None,
    };
    let tune = cached.unwrap_or_else(|| {
        let mut tune = measure(ctx);
        // Validation layers slow the frame several times over (37.8 against 10.3 ms on the
        // H100), so a validated process's measurement is not kept for others.
        if matches!(tune.source, TuneSource::Measured(_)) {
            let written = path
                .as_ref()
                .filter(|_| !ctx.validation_enabled())
                .filter(|p| write_cache(p, &key, &tune.to_line(&key)).is_ok());
            tune.source = TuneSource::Measured(written.cloned());
        }
        tune
    });
    resolved.push((key, tune.clone()));
    tune
}

/// The workload's size on `kind`: width, height, caustics-map side.
fn workload_size(kind: DeviceKind) -> (u32, u32, u32) {
    match kind {
        DeviceKind::Cpu => (96, 54, 128),
        _ => (960, 540, 1024),
    }
}

/// The median frame time of `settings` on the default scene seen through `camera`, and the
/// median of its caustics-map passes' time, or why it could not run.
fn time_frames(
    ctx: &Arc<Context>,
    scene: &Scene,
    camera: &caustics_core::scene::Camera,
    settings: &GpuRenderSettings,
) -> Result<(f64, f64), String> {
    let mut renderer =
        GpuRenderer::new(ctx.clone(), scene, camera, settings).map_err(|e| e.to_string())?;
    let mut frames = Vec::new();
    let mut maps = Vec::new();
    for k in 0..4u32 {
        let start = Instant::now();
        let passes = renderer
            .run_frame(k as f32 / 60.0)
            .map_err(|e| e.to_string())?;
        let host = start.elapsed().as_secs_f64() * 1e3;
        if k > 0 {
            frames.push(renderer.frame_milliseconds().unwrap_or(host));
            maps.push(
                passes
                    .iter()
                    .filter(|p| p.name == "caustics map" || p.name == "caustics map copy")
                    .map(|p| p.milliseconds)
                    .sum::<f64>(),
            );
        }
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    Ok((median(frames), median(maps)))
}

/// Runs the self-benchmark of the module header.
fn measure(ctx: &Arc<Context>) -> AutoTune {
    let kind = ctx.device_info().kind;
    let (w, h, map) = workload_size(kind);
    let mut scene = Scene::builtin_default();
    scene.render.caustics_map = map;
    let above = scene.camera;
    let mut below_scene = scene.clone();
    let Some(below) = below_scene.apply_preset("below") else {
        return AutoTune::fixed("the default scene has no `below` view");
    };
    let hulls = BeamPass::missing_feature(ctx).is_none();
    // Every choice named: a setting left `auto` would resolve through this measurement.
    let base = GpuRenderSettings {
        caustics_map: map,
        caustics_map_method: CausticsMapMethod::Raster,
        underwater_beams: match hulls {
            true => UnderwaterBeams::Hulls,
            false => UnderwaterBeams::Gather,
        },
        ..GpuRenderSettings::for_scene(&scene, w, h)
    };
    let mut trace_timings = Vec::new();
    let mut raster_maps = Vec::new();
    let mut failures = Vec::new();
    for backend in preferred_backends(kind) {
        if backend == TraceBackend::Cpu {
            continue;
        }
        let settings = GpuRenderSettings {
            trace: TraceChoice::Backend(backend),
            ..base
        };
        match time_frames(ctx, &scene, &above, &settings) {
            Ok((median_ms, map_ms)) => {
                trace_timings.push(Timing {
                    candidate: backend,
                    median_ms,
                });
                raster_maps.push((backend, map_ms));
            }
            Err(e) => failures.push(format!("{backend}: {e}")),
        }
    }
    let Some(trace) = choose(&trace_timings) else {
        return AutoTune::fixed(format!(
            "no GPU trace backend ran ({})",
            failures.join("; ")
        ));
    };
    let mut map_timings: Vec<Timing<MapMethod>> = raster_maps
        .iter()
        .filter(|(b, _)| *b == trace)
        .map(|&(_, median_ms)| Timing {
            candidate: MapMethod::Raster,
            median_ms,
        })
        .collect();
    let traced = GpuRenderSettings {
        trace: TraceChoice::Backend(trace),
        caustics_map_method: CausticsMapMethod::Traced,
        ..base
    };
    if let Ok((_, median_ms)) = time_frames(ctx, &scene, &above, &traced) {
        map_timings.push(Timing {
            candidate: MapMethod::Traced,
            median_ms,
        });
    }
    let mut beam_timings = Vec::new();
    let candidates: &[UnderwaterBeams] = match hulls {
        true => &[UnderwaterBeams::Hulls, UnderwaterBeams::Gather],
        false => &[UnderwaterBeams::Gather],
    };
    for &beams in candidates {
        let settings = GpuRenderSettings {
            trace: TraceChoice::Backend(trace),
            underwater_beams: beams,
            ..base
        };
        if let Ok((median_ms, _)) = time_frames(ctx, &below_scene, &below, &settings) {
            beam_timings.push(Timing {
                candidate: beams,
                median_ms,
            });
        }
    }
    AutoTune {
        trace: Some(trace),
        underwater_beams: choose(&beam_timings),
        caustics_map: choose(&map_timings),
        trace_timings,
        beam_timings,
        map_timings,
        source: TuneSource::Measured(None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t<T>(candidate: T, median_ms: f64) -> Timing<T> {
        Timing {
            candidate,
            median_ms,
        }
    }

    #[test]
    fn the_fixed_order_stands_unless_another_is_clearly_faster() {
        assert_eq!(choose::<u8>(&[]), None);
        assert_eq!(choose(&[t(1, 10.0)]), Some(1));
        // 1.2x faster: within the spread, the first stands.
        assert_eq!(choose(&[t(1, 12.0), t(2, 10.0)]), Some(1));
        // 1.3x and more: the fastest.
        assert_eq!(choose(&[t(1, 13.0), t(2, 10.0)]), Some(2));
        assert_eq!(choose(&[t(1, 643.0), t(2, 59.0), t(3, 70.0)]), Some(2));
        // The first is the fastest.
        assert_eq!(choose(&[t(1, 5.0), t(2, 10.0)]), Some(1));
    }

    #[test]
    fn a_cache_line_reads_back_as_written() {
        let tune = AutoTune {
            trace: Some(TraceBackend::RtPipeline),
            underwater_beams: Some(UnderwaterBeams::Gather),
            trace_timings: vec![
                t(TraceBackend::RtPipeline, 29.3),
                t(TraceBackend::ComputeBvh, 30.25),
            ],
            beam_timings: vec![
                t(UnderwaterBeams::Hulls, 682.5),
                t(UnderwaterBeams::Gather, 79.0),
            ],
            caustics_map: Some(MapMethod::Traced),
            map_timings: vec![t(MapMethod::Raster, 7.2), t(MapMethod::Traced, 1.5)],
            source: TuneSource::Measured(None),
        };
        let key = "NVIDIA H200 [10de:2335] NVIDIA 580.159.4.0 | caustics 0.1.0 workload 1";
        let text = format!("other device\t-\t-\t-\t\n{}\n", tune.to_line(key));
        let path = PathBuf::from("/tmp/auto_tune.txt");
        let back = AutoTune::from_cache(&text, key, path.clone()).expect("reads back");
        assert_eq!(
            back,
            AutoTune {
                source: TuneSource::Cached(path.clone()),
                ..tune
            }
        );
        // Another device's line, a damaged line and a missing key read as nothing.
        assert_eq!(
            AutoTune::from_cache(&text, "other device", path.clone()).map(|t| t.trace),
            Some(None)
        );
        assert!(AutoTune::from_cache("k\tnot-a-backend\t-\t-\t", "k", path.clone()).is_none());
        assert!(AutoTune::from_cache("k\t-\t-\t-\ttrace:cpu=NaN", "k", path.clone()).is_none());
        // A line of the first workload's four fields is measured again.
        assert!(AutoTune::from_cache("k\t-\t-\t", "k", path.clone()).is_none());
        assert!(AutoTune::from_cache(&text, "absent", path).is_none());
    }
}
