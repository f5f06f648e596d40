//! Writing results. Renders: a tone-mapped 8-bit sRGB PNG of the beauty layer and a linear
//! single-part multi-layer OpenEXR file whose channels are named `layer.channel`
//! (`beauty.R`, `direct.G`, `depth.Z`, `normal.X`, ...), which compositors read as layers.
//! Trace benchmarks (`bench::Report`) and GPU-frame benchmarks (`frame_bench::Report`): a
//! Markdown table for the terminal and BENCHMARKS.md, and a JSON file with the device, the
//! driver and every row or pass (written by hand: the workspace has no JSON dependency).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use caustics_core::image::ImageRgb;
use caustics_gpu::TraceBackend;
use caustics_reference::Layers;
use glam::Vec3;

use crate::bench::frame::{Report as FrameReport, Series};
use crate::bench::rays::{self as bench, Clock, Report, Row};

/// Zero-padded digits of the frame numbers of a sequence of `frames`: at least four, more
/// when the last frame number needs them.
pub fn frame_digits(frames: u32) -> usize {
    frames.saturating_sub(1).to_string().len().max(4)
}

/// `path` with `_` and frame `index` (zero-padded to `digits`) before its extension:
/// `caustics.png` becomes `caustics_0007.png`.
pub fn frame_path(path: &Path, index: u32, digits: usize) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut name = format!("{stem}_{index:0digits$}");
    if let Some(ext) = path.extension() {
        name.push('.');
        name.push_str(&ext.to_string_lossy());
    }
    path.with_file_name(name)
}

/// Middle grey the log-average luminance maps to before the exposure offset.
const KEY: f32 = 0.18;

/// Scale from radiance to display-referred values: the log-average luminance of the beauty
/// layer maps to middle grey (Reinhard et al. 2002), times 2^exposure.
pub fn exposure_scale(beauty: &ImageRgb, exposure_ev: f32) -> f32 {
    let mut sum = 0.0f64;
    let mut count = 0usize;
    for p in &beauty.pixels {
        let l = luminance(*p);
        if l.is_finite() && l > 0.0 {
            sum += (l as f64 + 1e-6).ln();
            count += 1;
        }
    }
    let log_average = if count == 0 {
        1.0
    } else {
        (sum / count as f64).exp() as f32
    };
    KEY / log_average * exposure_ev.exp2()
}

pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// The ACES filmic curve fitted by Narkowicz (2015), applied per channel.
fn filmic(x: f32) -> f32 {
    let x = x.max(0.0);
    ((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)).clamp(0.0, 1.0)
}

fn srgb_encode(x: f32) -> f32 {
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// Tone-maps `image` to 8-bit sRGB.
pub fn tonemap(image: &ImageRgb, scale: f32) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(image.pixels.len() * 3);
    for p in &image.pixels {
        for c in [p.x, p.y, p.z] {
            let v = if c.is_finite() { c * scale } else { 0.0 };
            bytes.push((srgb_encode(filmic(v)) * 255.0 + 0.5) as u8);
        }
    }
    bytes
}

pub fn write_png(path: &Path, image: &ImageRgb, exposure_ev: f32) -> Result<()> {
    let scale = exposure_scale(image, exposure_ev);
    write_srgb_png(path, image.width, image.height, &tonemap(image, scale))
}

/// Writes `width * height` 8-bit sRGB RGB pixels (row 0 at the top) as a PNG tagged sRGB,
/// atomically ([`write_atomically`]).
pub fn write_srgb_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    write_atomically(path, |file| {
        let mut encoder = png::Encoder::new(file, width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(rgb)?;
        writer.finish()?;
        Ok(())
    })
}

/// The environment variable of the output fault hook: `CAUSTICS_FAULT_WRITE=N` makes every
/// output file fail after its first N bytes, as a full disk would (for the tests that a
/// failed write leaves no truncated file and keeps an earlier one).
pub const FAULT_WRITE_VARIABLE: &str = "CAUSTICS_FAULT_WRITE";

/// Writes `path` through `write` into a temporary file beside it, then renames it into
/// place: a failure part-way leaves neither a truncated file nor a damaged earlier one at
/// `path` (the temporary file is removed).
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(
        &mut dyn std::io::Write,
    ) -> std::result::Result<(), Box<dyn std::error::Error + Send + Sync>>,
) -> Result<()> {
    let name = path
        .file_name()
        .with_context(|| format!("`{}` names no file", path.display()))?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".tmp-{}", std::process::id()));
    let tmp = path.with_file_name(tmp_name);
    if let Some(dir) = path.parent()
        && !dir.as_os_str().is_empty()
        && !dir.is_dir()
    {
        bail!(
            "cannot write `{}`: the folder `{}` does not exist",
            path.display(),
            dir.display()
        );
    }
    let result = (|| -> Result<()> {
        let file = std::fs::File::create(&tmp)
            .with_context(|| format!("cannot create `{}`", tmp.display()))?;
        let limit = std::env::var(FAULT_WRITE_VARIABLE)
            .ok()
            .and_then(|v| v.trim().parse::<u64>().ok());
        let mut out = FaultyWriter {
            inner: std::io::BufWriter::new(file),
            left: limit,
        };
        write(&mut out).map_err(|e| anyhow::anyhow!("{e}"))?;
        let file = out
            .inner
            .into_inner()
            .map_err(|e| anyhow::anyhow!("{}", e.error()))?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)?;
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.with_context(|| format!("cannot write `{}`", path.display()))
}

/// A writer that fails once `left` bytes are written (no limit when `None`).
struct FaultyWriter<W> {
    inner: W,
    left: Option<u64>,
}

impl<W: std::io::Write> std::io::Write for FaultyWriter<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = match self.left {
            Some(0) => {
                return Err(std::io::Error::other(format!(
                    "{FAULT_WRITE_VARIABLE}: the injected write fault"
                )));
            }
            Some(left) => buf.len().min(left as usize),
            None => buf.len(),
        };
        let written = self.inner.write(&buf[..n])?;
        if let Some(left) = &mut self.left {
            *left -= written as u64;
        }
        Ok(written)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// The channel names of colour layers and of the normal layer.
const RGB: [&str; 3] = ["R", "G", "B"];
const XYZ: [&str; 3] = ["X", "Y", "Z"];

/// Writes one multi-layer EXR: each `(name, image, channel names)` becomes channels
/// `name.R` and so on, plus `depth.Z`, with `comment` in the header.
fn write_layers(
    path: &Path,
    (w, h): (u32, u32),
    layers: &[(&str, &ImageRgb, [&str; 3])],
    depth: &[f32],
    comment: &str,
) -> Result<()> {
    use exr::prelude::*;
    let mut channels: Vec<AnyChannel<FlatSamples>> = Vec::new();
    for (name, image, names) in layers {
        for (k, c) in names.iter().enumerate() {
            let samples = image.pixels.iter().map(|p| p[k]).collect();
            channels.push(AnyChannel::new(
                format!("{name}.{c}").as_str(),
                FlatSamples::F32(samples),
            ));
        }
    }
    channels.push(AnyChannel::new("depth.Z", FlatSamples::F32(depth.to_vec())));
    let mut attributes = LayerAttributes::named("caustics");
    attributes.comments = Some(Text::from(comment));
    let layer = Layer::new(
        (w as usize, h as usize),
        attributes,
        Encoding::FAST_LOSSLESS,
        AnyChannels::sort(channels.into()),
    );
    // Encoded in memory (the encoder seeks), then written atomically.
    let mut bytes = std::io::Cursor::new(Vec::new());
    Image::from_layer(layer)
        .write()
        .to_buffered(&mut bytes)
        .with_context(|| format!("cannot encode `{}`", path.display()))?;
    write_atomically(path, |out| {
        out.write_all(bytes.get_ref())?;
        Ok(())
    })
}

/// Writes every radiance layer and the auxiliary buffers as one multi-layer EXR.
pub fn write_exr(path: &Path, layers: &Layers) -> Result<()> {
    write_layers(
        path,
        (layers.beauty.width, layers.beauty.height),
        &[
            ("beauty", &layers.beauty, RGB),
            ("direct", &layers.direct, RGB),
            ("surface_caustics", &layers.surface_caustics, RGB),
            ("volumetric", &layers.volumetric, RGB),
            ("environment", &layers.environment, RGB),
            ("normal", &layers.normal, XYZ),
            ("albedo", &layers.albedo, RGB),
        ],
        &layers.depth.pixels,
        "linear radiance in W m^-2 sr^-1; beauty = direct + surface_caustics + volumetric + environment",
    )
}

/// Writes the GPU frame's layers as one multi-layer EXR, channels named as in [`write_exr`]:
/// `beauty`, `direct`, `surface_caustics` (radiance), `volumetric`, `environment` (the sky
/// seen directly, through the water and in its mirror image, and the sky light on the
/// surfaces when the scene's sky lights it), `normal`, `albedo` and
/// `depth`, the reference renderer's layers; plus `surface_irradiance` (W/m^2 on the surface
/// seen, before the albedo / pi and the view transmittance) and `view_transmittance` (RGB
/// throughput from the camera to that surface).
pub fn write_gpu_exr(path: &Path, images: &caustics_frame::FrameImages) -> Result<()> {
    write_layers(
        path,
        (images.beauty.width, images.beauty.height),
        &[
            ("beauty", &images.beauty, RGB),
            ("direct", &images.direct, RGB),
            ("surface_caustics", &images.surface_caustics, RGB),
            ("surface_irradiance", &images.surface_irradiance, RGB),
            ("volumetric", &images.volumetric, RGB),
            ("environment", &images.environment, RGB),
            ("view_transmittance", &images.view_transmittance, RGB),
            ("normal", &images.normal, XYZ),
            ("albedo", &images.albedo, RGB),
        ],
        &images.depth,
        "GPU path; linear radiance in W m^-2 sr^-1; beauty = direct + surface_caustics + \
         volumetric + environment; surface_irradiance in W m^-2; view_transmittance unitless",
    )
}

/// Milliseconds with about four significant digits.
fn ms(v: f64) -> String {
    if v < 1.0 {
        format!("{v:.4}")
    } else if v < 100.0 {
        format!("{v:.3}")
    } else {
        format!("{v:.1}")
    }
}

fn mrays(v: f64) -> String {
    if v < 10.0 {
        format!("{v:.3}")
    } else {
        format!("{v:.1}")
    }
}

/// How a row compares with the CPU oracle, for the table.
fn agreement_cell(row: &Row) -> String {
    if row.backend == TraceBackend::Cpu {
        return "(is the oracle)".to_string();
    }
    let a = &row.agreement;
    let mut cell = format!("{:.2} % of {}", 100.0 * a.fraction_same_ids(), a.rays);
    if a.hit_miss_mismatches > 0 {
        let _ = write!(cell, ", {} hit/miss differ", a.hit_miss_mismatches);
    }
    if !row.agrees() {
        cell.push_str(" DISAGREES");
    }
    cell
}

/// The benchmark as a Markdown table, one row per measurement, then notes: how each clock
/// works, the device, backends left out and failed measurements.
pub fn bench_table(report: &Report) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "| backend | clock | triangles | rays | median ms | p95 ms | Mrays/s | same hits as CPU oracle |"
    );
    let _ = writeln!(t, "|---|---|---|---|---|---|---|---|");
    for r in &report.rows {
        let clock = match r.clock {
            Clock::GpuTimestamps => "gpu".to_string(),
            Clock::Host => format!("host, {} threads", report.host_threads),
        };
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} ({}^2) | {} | {} | {} | {} |",
            r.backend,
            clock,
            r.scene.triangles,
            r.rays,
            r.grid,
            ms(r.median_ms),
            r.p95_ms.map_or("-".to_string(), ms),
            mrays(r.mrays_per_s),
            agreement_cell(r)
        );
    }
    let _ = writeln!(t);
    let _ = writeln!(
        t,
        "Median and p95 of {} timed runs after 1 warm-up (p95 from {} runs up). gpu: GPU \
         timestamps around Tracer::record, one submission per run. host: wall clock of \
         Tracer::trace on the host (or of the whole submission, on a device without \
         timestamps). The oracle check compares up to {} evenly spaced rays.",
        report.repeat,
        bench::P95_MIN_RUNS,
        bench::ORACLE_SAMPLE
    );
    match (&report.device, &report.no_device) {
        (Some(d), _) => {
            let _ = writeln!(
                t,
                "Device: {} ({}), driver {}, Vulkan {}{}.",
                d.name,
                d.kind,
                d.driver,
                d.api,
                if report.validation {
                    ", validation on (timings are not representative)"
                } else {
                    ""
                }
            );
        }
        (None, Some(why)) => {
            let _ = writeln!(t, "Device: none ({why}).");
        }
        (None, None) => {
            let _ = writeln!(
                t,
                "Device: none opened (only the CPU backend was asked for)."
            );
        }
    }
    for s in &report.skipped {
        let what = match (s.triangles, s.grid) {
            (None, _) => "not available".to_string(),
            (Some(n), None) => format!("failed on {n} triangles"),
            (Some(n), Some(g)) => format!("failed on {n} triangles, {g}^2 rays"),
        };
        let _ = writeln!(t, "{}: {what}: {}", s.backend, s.reason);
    }
    let disagree: Vec<String> = report
        .rows
        .iter()
        .filter(|r| !r.agrees())
        .map(|r| {
            format!(
                "{} ({} triangles, {}^2 rays)",
                r.backend, r.scene.triangles, r.grid
            )
        })
        .collect();
    if !disagree.is_empty() {
        let _ = writeln!(
            t,
            "WARNING: hits differ from the CPU oracle beyond {:.1} %: {}",
            100.0 * (1.0 - bench::AGREEMENT_BAR),
            disagree.join(", ")
        );
    }
    t
}

/// A JSON string literal.
fn json_str(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 => {
                let _ = write!(out, "\\u{:04x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// A JSON number; JSON has no NaN or infinity, so those become `null`.
fn json_num(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        "null".to_string()
    }
}

fn json_opt_str(v: Option<&str>) -> String {
    v.map_or("null".to_string(), json_str)
}

/// The benchmark as JSON: the command line, the device and driver, the settings, every row
/// (with all run times) and every backend left out.
pub fn bench_json(report: &Report, command: &str) -> String {
    let mut j = String::new();
    let d = report.device.as_ref();
    let _ = writeln!(j, "{{");
    let _ = writeln!(j, "  \"command\": {},", json_str(command));
    let _ = writeln!(j, "  \"workload\": {},", json_str(bench::WORKLOAD));
    let _ = writeln!(
        j,
        "  \"device\": {},",
        json_opt_str(d.map(|d| d.name.as_str()))
    );
    let _ = writeln!(
        j,
        "  \"device_kind\": {},",
        json_opt_str(d.map(|d| d.kind.as_str()))
    );
    let _ = writeln!(
        j,
        "  \"driver\": {},",
        json_opt_str(d.map(|d| d.driver.as_str()))
    );
    let _ = writeln!(
        j,
        "  \"vulkan\": {},",
        json_opt_str(d.map(|d| d.api.as_str()))
    );
    let _ = writeln!(
        j,
        "  \"no_device\": {},",
        json_opt_str(report.no_device.as_deref())
    );
    let _ = writeln!(j, "  \"host_threads\": {},", report.host_threads);
    let _ = writeln!(j, "  \"validation\": {},", report.validation);
    let _ = writeln!(j, "  \"repeat\": {},", report.repeat);
    let _ = writeln!(j, "  \"warmup_runs\": 1,");
    let _ = writeln!(j, "  \"oracle_sample\": {},", bench::ORACLE_SAMPLE);
    let _ = writeln!(j, "  \"rows\": [");
    for (k, r) in report.rows.iter().enumerate() {
        let a = &r.agreement;
        let times: Vec<String> = r.times_ms.iter().map(|t| json_num(*t)).collect();
        let _ = writeln!(j, "    {{");
        let _ = writeln!(j, "      \"backend\": {},", json_str(r.backend.name()));
        let _ = writeln!(j, "      \"clock\": {},", json_str(r.clock.name()));
        let _ = writeln!(j, "      \"triangles\": {},", r.scene.triangles);
        let _ = writeln!(j, "      \"instances\": {},", r.scene.instances);
        let _ = writeln!(j, "      \"meshes\": {},", r.scene.meshes);
        let _ = writeln!(j, "      \"build_ms\": {},", json_num(r.build_ms));
        let _ = writeln!(j, "      \"ray_grid\": {},", r.grid);
        let _ = writeln!(j, "      \"rays\": {},", r.rays);
        let _ = writeln!(j, "      \"median_ms\": {},", json_num(r.median_ms));
        let _ = writeln!(
            j,
            "      \"p95_ms\": {},",
            r.p95_ms.map_or("null".to_string(), json_num)
        );
        let _ = writeln!(j, "      \"min_ms\": {},", json_num(r.min_ms));
        let _ = writeln!(j, "      \"mrays_per_s\": {},", json_num(r.mrays_per_s));
        let _ = writeln!(j, "      \"times_ms\": [{}],", times.join(", "));
        let _ = writeln!(j, "      \"oracle_checked_rays\": {},", a.rays);
        let _ = writeln!(j, "      \"oracle_same_ids\": {},", a.same_ids);
        let _ = writeln!(
            j,
            "      \"oracle_hit_miss_mismatches\": {},",
            a.hit_miss_mismatches
        );
        let _ = writeln!(
            j,
            "      \"oracle_max_t_relative_error\": {},",
            json_num(f64::from(a.max_t_relative_error))
        );
        let _ = writeln!(
            j,
            "      \"oracle_hit_fraction\": {},",
            json_num(r.oracle_hit_fraction)
        );
        let _ = writeln!(j, "      \"agrees_with_oracle\": {}", r.agrees());
        let comma = if k + 1 < report.rows.len() { "," } else { "" };
        let _ = writeln!(j, "    }}{comma}");
    }
    let _ = writeln!(j, "  ],");
    let _ = writeln!(j, "  \"skipped\": [");
    for (k, s) in report.skipped.iter().enumerate() {
        let comma = if k + 1 < report.skipped.len() {
            ","
        } else {
            ""
        };
        let _ = writeln!(
            j,
            "    {{\"backend\": {}, \"triangles\": {}, \"ray_grid\": {}, \"reason\": {}}}{comma}",
            json_str(s.backend.name()),
            s.triangles.map_or("null".to_string(), |n| n.to_string()),
            s.grid.map_or("null".to_string(), |n| n.to_string()),
            json_str(&s.reason)
        );
    }
    let _ = writeln!(j, "  ]");
    let _ = writeln!(j, "}}");
    j
}

pub fn write_bench_json(path: &Path, report: &Report, command: &str) -> Result<()> {
    let json = bench_json(report, command);
    write_atomically(path, |out| {
        out.write_all(json.as_bytes())?;
        Ok(())
    })
}

/// The frame benchmark as a Markdown table (one row per pass, then the total and the host
/// time), then notes: how it was measured, the settings and the device.
/// The end of `bench --soak`: frames, what the allocator held after the warm-up and after
/// the last frame, the buffers and images made in between, and the frame times' drift (the
/// median of the last tenth of the frames against the first tenth's).
pub fn soak_summary(report: &FrameReport) -> String {
    let (a, b) = (&report.memory_after_warmup, &report.memory_after_last);
    let mib = |x: u64| x as f64 / (1024.0 * 1024.0);
    let drift = |s: &Series| {
        let n = (s.samples_ms.len() / 10).max(1);
        let median = |v: &[f64]| crate::bench::rays::statistics(v).0;
        let first = median(&s.samples_ms[..n]);
        let last = median(&s.samples_ms[s.samples_ms.len() - n..]);
        format!(
            "{first:.3} ms over the first {n} frames, {last:.3} ms over the last {n} ({:+.1} %)",
            100.0 * (last - first) / first.max(1e-9)
        )
    };
    let mut out = String::new();
    let _ = writeln!(
        out,
        "\nSoak: {} frames after {} warm-up frames at {}x{}, the clock at {:.4} s a frame, \
         validation {}",
        report.frames,
        report.warmup,
        report.width,
        report.height,
        crate::bench::frame::FRAME_STEP_S,
        if report.validation { "on" } else { "off" }
    );
    let _ = writeln!(
        out,
        "  allocations: {} after the warm-up, {} after the last frame",
        a.allocations, b.allocations
    );
    let _ = writeln!(
        out,
        "  memory: {:.2} MiB allocated, {:.2} MiB reserved after the warm-up; {:.2} MiB, \
         {:.2} MiB after the last frame",
        mib(a.allocated_bytes),
        mib(a.reserved_bytes),
        mib(b.allocated_bytes),
        mib(b.reserved_bytes)
    );
    let _ = writeln!(
        out,
        "  buffers and images made during the timed frames: {}; live after: {} buffers, {} \
         images",
        b.created - a.created.min(b.created),
        b.live_buffers,
        b.live_images
    );
    let _ = writeln!(out, "  GPU span per frame: {}", drift(&report.total));
    let _ = writeln!(out, "  host time per frame: {}", drift(&report.host));
    out
}

pub fn frame_bench_table(report: &FrameReport) -> String {
    let mut t = String::new();
    let _ = writeln!(t, "| pass | median ms | p95 ms | min ms | max ms |");
    let _ = writeln!(t, "|---|---|---|---|---|");
    let row = |t: &mut String, s: &Series, bold: bool| {
        let name = if bold {
            format!("**{}**", s.name)
        } else {
            s.name.clone()
        };
        let _ = writeln!(
            t,
            "| {name} | {} | {} | {} | {} |",
            ms(s.median_ms),
            s.p95_ms.map_or("-".to_string(), ms),
            ms(s.min_ms),
            ms(s.max_ms)
        );
    };
    for p in &report.passes {
        row(&mut t, p, false);
    }
    row(&mut t, &report.total, true);
    row(&mut t, &report.host, false);
    let _ = writeln!(t);
    let d = &report.device;
    let _ = writeln!(
        t,
        "GPU milliseconds per pass from timestamp queries, median and p95 over {} frames after \
         {} warm-up frames (p95 from {} frames up); total: each frame's GPU span, first command to last (overlapping passes count once); host \
         frame: wall clock of one frame's water, uploads, recording, submission and wait (no \
         read-back). Frame k is the scene at k/60 s.",
        report.frames,
        report.warmup,
        bench::P95_MIN_RUNS
    );
    let _ = writeln!(
        t,
        "Settings: {}x{}, caustics map {}^2, scene {}, camera {}, trace backend {}, \
         underwater beams {}, gather resolution {}, surface caustics {}, caustics map {}.",
        report.width,
        report.height,
        report.caustics_map,
        report.scene,
        report.camera,
        report.trace_backend,
        report.underwater_beams.name(),
        report.gather_resolution.name(),
        report.surface_caustics.name(),
        report.caustics_map_method.name()
    );
    let _ = writeln!(
        t,
        "Host: {:.2} submissions a frame, each waited for (the frame's and the tracer's \
         updates); host CPU time {} a frame.",
        report.submissions_per_frame,
        match report.host_cpu_ms_per_frame {
            Some(ms) => format!("{ms:.3} ms"),
            None => "unknown".to_string(),
        }
    );
    let _ = writeln!(
        t,
        "Device: {} ({}), driver {}, Vulkan {}{}.",
        d.name,
        d.kind,
        d.driver,
        d.api,
        if report.validation {
            ", validation on (timings are not representative)"
        } else {
            ""
        }
    );
    t
}

fn json_series(s: &Series, indent: &str) -> String {
    let samples: Vec<String> = s.samples_ms.iter().map(|v| json_num(*v)).collect();
    format!(
        "{{\"name\": {}, \"median_ms\": {}, \"p95_ms\": {}, \"min_ms\": {}, \"max_ms\": {},\n{indent}  \"samples_ms\": [{}]}}",
        json_str(&s.name),
        json_num(s.median_ms),
        s.p95_ms.map_or("null".to_string(), json_num),
        json_num(s.min_ms),
        json_num(s.max_ms),
        samples.join(", ")
    )
}

fn json_memory(m: &caustics_gpu::MemoryUsage) -> String {
    format!(
        "{{\"allocations\": {}, \"allocated_bytes\": {}, \"reserved_bytes\": {}, \"blocks\": {}, \"live_buffers\": {}, \"live_images\": {}, \"objects_created\": {}}}",
        m.allocations,
        m.allocated_bytes,
        m.reserved_bytes,
        m.blocks,
        m.live_buffers,
        m.live_images,
        m.created
    )
}

/// The frame benchmark as JSON: the command line, the device and driver, the settings, every
/// pass with its statistics and all samples, the total and host series, and the allocator
/// after the warm-up and after the last frame.
pub fn frame_bench_json(report: &FrameReport, command: &str) -> String {
    let mut j = String::new();
    let d = &report.device;
    let _ = writeln!(j, "{{");
    let _ = writeln!(j, "  \"command\": {},", json_str(command));
    let _ = writeln!(j, "  \"benchmark\": \"gpu frame\",");
    let _ = writeln!(j, "  \"device\": {},", json_str(&d.name));
    let _ = writeln!(j, "  \"device_kind\": {},", json_str(&d.kind));
    let _ = writeln!(j, "  \"driver\": {},", json_str(&d.driver));
    let _ = writeln!(j, "  \"vulkan\": {},", json_str(&d.api));
    let _ = writeln!(j, "  \"validation\": {},", report.validation);
    let _ = writeln!(j, "  \"settings\": {{");
    let _ = writeln!(j, "    \"scene\": {},", json_str(&report.scene));
    let _ = writeln!(j, "    \"camera\": {},", json_str(&report.camera));
    let _ = writeln!(j, "    \"width\": {},", report.width);
    let _ = writeln!(j, "    \"height\": {},", report.height);
    let _ = writeln!(j, "    \"caustics_map\": {},", report.caustics_map);
    let _ = writeln!(
        j,
        "    \"trace_backend\": {},",
        json_str(report.trace_backend.name())
    );
    let _ = writeln!(
        j,
        "    \"underwater_beams\": {},",
        json_str(report.underwater_beams.name())
    );
    let _ = writeln!(
        j,
        "    \"gather_resolution\": {},",
        json_str(report.gather_resolution.name())
    );
    let _ = writeln!(
        j,
        "    \"surface_caustics\": {},",
        json_str(report.surface_caustics.name())
    );
    let _ = writeln!(
        j,
        "    \"caustics_map_method\": {},",
        json_str(report.caustics_map_method.name())
    );
    let _ = writeln!(j, "    \"frames\": {},", report.frames);
    let _ = writeln!(j, "    \"warmup_frames\": {},", report.warmup);
    let _ = writeln!(
        j,
        "    \"frame_step_s\": {}",
        json_num(crate::bench::frame::FRAME_STEP_S)
    );
    let _ = writeln!(j, "  }},");
    let _ = writeln!(j, "  \"passes\": [");
    for (k, p) in report.passes.iter().enumerate() {
        let comma = if k + 1 < report.passes.len() { "," } else { "" };
        let _ = writeln!(j, "    {}{comma}", json_series(p, "    "));
    }
    let _ = writeln!(j, "  ],");
    let _ = writeln!(j, "  \"total\": {},", json_series(&report.total, "  "));
    let _ = writeln!(j, "  \"host_frame\": {},", json_series(&report.host, "  "));
    let _ = writeln!(
        j,
        "  \"memory_after_warmup\": {},",
        json_memory(&report.memory_after_warmup)
    );
    let _ = writeln!(
        j,
        "  \"memory_after_last_frame\": {},",
        json_memory(&report.memory_after_last)
    );
    let _ = writeln!(
        j,
        "  \"objects_created_per_frame\": {},",
        json_num(report.objects_created_per_frame())
    );
    let _ = writeln!(
        j,
        "  \"submissions_per_frame\": {},",
        json_num(report.submissions_per_frame)
    );
    let _ = writeln!(
        j,
        "  \"host_waits_per_frame\": {},",
        json_num(report.submissions_per_frame)
    );
    let _ = writeln!(
        j,
        "  \"host_cpu_ms_per_frame\": {}",
        report
            .host_cpu_ms_per_frame
            .map_or("null".to_string(), json_num)
    );
    let _ = writeln!(j, "}}");
    j
}

pub fn write_frame_bench_json(path: &Path, report: &FrameReport, command: &str) -> Result<()> {
    let json = frame_bench_json(report, command);
    write_atomically(path, |out| {
        out.write_all(json.as_bytes())?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_paths_are_zero_padded_before_the_extension() {
        assert_eq!(frame_digits(1), 4);
        assert_eq!(frame_digits(10_000), 4);
        assert_eq!(frame_digits(10_001), 5);
        assert_eq!(
            frame_path(Path::new("caustics.png"), 7, 4),
            PathBuf::from("caustics_0007.png")
        );
        assert_eq!(
            frame_path(Path::new("out/run.1.exr"), 12345, 5),
            PathBuf::from("out/run.1_12345.exr")
        );
    }

    #[test]
    fn json_strings_are_escaped() {
        assert_eq!(json_str("a\"b\\c\n\u{1}"), "\"a\\\"b\\\\c\\n\\u0001\"");
        assert_eq!(json_num(f64::NAN), "null");
        assert_eq!(json_num(0.5), "0.5");
    }
}
