//! Tessendorf FFT ocean ("Simulating Ocean Water", 2001) on a periodic square tile.
//!
//! Input: an [`FftOcean`] (spectrum, wind, seed, tile side L, choppiness lambda, amplitude
//! scale), an FFT size M (a power of two) and a time. Output: [`OceanFields`], the height,
//! slope, choppy displacement and displacement-derivative fields sampled on the M x M tile,
//! and from them a [`WaterGrid`].
//!
//! Layout: bin (n, m), n and m in [-M/2, M/2), has wave vector k = 2 pi (n, m) / L and array
//! index `a + M b`, a = n mod M (x), b = m mod M (z); spatial sample (a, b) sits at world
//! (a L / M, b L / M) plus any multiple of L (the tile is anchored at the world origin and
//! repeats). Fields are `f(x) = sum_k f~(k) exp(i k . x)`, rustfft's unnormalised inverse
//! (no 1/M^2). The bin k = 0 (the mean height) and the Nyquist row and column (n or m = -M/2,
//! whose -k aliases onto itself, so i k h~ would not be real there) are zero.
//!
//! Amplitudes, with Psi the directional spectrum of [`super::spectrum`] (its integral over
//! the k plane is the height variance) and dk = 2 pi / L:
//!
//! ```text
//! h0(k) = amplitude_scale * sqrt(Psi(-k) dk^2 / 2) * (xi_r + i xi_i) / sqrt(2),
//! h~(k, t) = h0(k) e^{i w t} + conj(h0(-k)) e^{-i w t},   w = sqrt(g |k|),
//! ```
//!
//! xi_r, xi_i independent standard normals (Box-Muller on [`Pcg32`], bin (n, m) on stream
//! `(n + 32768) * 65536 + (m + 32768)`, so h0 depends only on the seed and (n, m) and changing
//! M keeps the common waves); Tessendorf's Ph(k) is Psi dk^2 / 2. With e^{+i w t} the wave of
//! h0(k) travels along -k, so it takes Psi(-k), and waves go downwind under JONSWAP's
//! one-sided spreading. The 1/2 makes E|h~(k,t)|^2 = (Psi(k) + Psi(-k)) dk^2 / 2, so by
//! Parseval the expected spatial variance is sum_k Psi(k) dk^2, the spectrum's Riemann sum.
//!
//! Fields: height h, slope i k h~, displacement D = -i k/|k| h~ and its derivatives
//! dDx/dx = kx^2/|k| h~, dDz/dz = kz^2/|k| h~, dDx/dz = dDz/dx = kx kz/|k| h~: eight real
//! fields packed pairwise into four complex inverse FFTs. Rest position x0 moves to
//! `P = (x0 - lambda Dx, h, z0 - lambda Dz)`: Tessendorf writes x + lambda D, but with his D
//! the minus sign is the one that sharpens crests (for h = A cos(k x), x - lambda D is his
//! Gerstner wave). Normals are the Jacobian-correct cross product `dP/dz0 x dP/dx0` of the
//! analytic tangents, whose y is the horizontal map's Jacobian determinant: where choppiness
//! folds the surface (J < 0) the normal points down, as the folded triangles do. Grid
//! vertices between samples interpolate all eight fields bilinearly with wrap-around and
//! take the normal from the interpolated derivatives.

use std::f64::consts::{FRAC_1_SQRT_2, TAU};

use glam::{DVec2, DVec3, Vec2, Vec3};
use rustfft::num_complex::{Complex32, Complex64};
use rustfft::{Fft, FftPlanner};

use super::spectrum::{deep_water_omega, directional_spectrum};
use super::{SurfaceSample, WaterGrid, build_grid, surface_normal};
use crate::rng::Pcg32;
use crate::scene::{FftOcean, Water};

/// The smallest FFT size [`fft_size_for`] and [`OceanTile::new`] use.
pub const MIN_FFT_SIZE: usize = 16;
/// The largest FFT size [`fft_size_for`] and [`OceanTile::new`] use.
pub const MAX_FFT_SIZE: usize = 512;

/// The FFT size for a water grid: the smallest power of two whose sample spacing L/M is no
/// coarser than the grid's finer vertex spacing, `M >= (resolution - 1) L / min(size.x,
/// size.y)`, clamped to [16, 512]. Finer FFT samples would only add waves the grid aliases;
/// coarser ones would leave the grid interpolating. For the seed demo's 128-vertex grid over
/// one tile this gives 128.
pub fn fft_size_for(water: &Water, ocean: &FftOcean) -> usize {
    let n = water.resolution.max(2) as f64;
    let side = water.size.x.min(water.size.y) as f64;
    clamp_fft_size((n - 1.0) * ocean.tile_size as f64 / side)
}

fn clamp_fft_size(wanted: f64) -> usize {
    let clamped = wanted
        .ceil()
        .clamp(MIN_FFT_SIZE as f64, MAX_FFT_SIZE as f64);
    let size = if clamped.is_nan() {
        MIN_FFT_SIZE
    } else {
        clamped as usize
    };
    size.next_power_of_two()
}

/// The signed wave index of array index `a` of an FFT of size `m`.
fn signed(a: usize, m: usize) -> i64 {
    if a < m / 2 {
        a as i64
    } else {
        a as i64 - m as i64
    }
}

/// The array index of bin -k for the bin at `idx`.
fn negated(idx: usize, m: usize) -> usize {
    let (a, b) = (idx % m, idx / m);
    (m - a) % m + m * ((m - b) % m)
}

/// Two independent standard normals for bin (n, m) by Box-Muller.
fn gaussian_pair(seed: u64, n: i64, m: i64) -> (f64, f64) {
    let stream = ((n + 32_768) as u64) << 16 | (m + 32_768) as u64;
    let mut rng = Pcg32::new(seed, stream);
    // 1 - u lies in (0, 1], so the logarithm is finite.
    let r = (-2.0 * (1.0 - rng.next_f64()).ln()).sqrt();
    let (s, c) = (TAU * rng.next_f64()).sin_cos();
    (r * c, r * s)
}

/// The time-independent part of an FFT ocean: h0(k) and w(k) on an M x M tile.
#[derive(Clone, Debug)]
pub struct OceanTile {
    size: usize,
    tile: f64,
    choppiness: f64,
    h0: Vec<Complex32>,
    omega: Vec<f32>,
}

impl OceanTile {
    /// Draws h0 for `ocean` on an FFT of `fft_size` (rounded up to a power of two and clamped
    /// to [16, 512]). Reuse the tile across frames: only [`OceanTile::fields`] depends on time.
    pub fn new(ocean: &FftOcean, fft_size: usize) -> Self {
        let m = clamp_fft_size(fft_size as f64);
        let tile = ocean.tile_size as f64;
        let dk = TAU / tile;
        let scale = ocean.amplitude_scale as f64;
        let mut h0 = vec![Complex32::ZERO; m * m];
        let mut omega = vec![0.0; m * m];
        for idx in 0..m * m {
            let (n, mm) = (signed(idx % m, m), signed(idx / m, m));
            let k = DVec2::new(n as f64, mm as f64) * dk;
            omega[idx] = deep_water_omega(k.length()) as f32;
            let nyquist = -(m as i64) / 2;
            if (n == 0 && mm == 0) || n == nyquist || mm == nyquist {
                continue;
            }
            let psi = directional_spectrum(ocean, -k);
            let amp = (0.5 * psi * dk * dk).sqrt() * FRAC_1_SQRT_2 * scale;
            if !(amp.is_finite() && amp != 0.0) {
                continue;
            }
            let (xr, xi) = gaussian_pair(ocean.seed, n, mm);
            h0[idx] = Complex32::new((amp * xr) as f32, (amp * xi) as f32);
        }
        Self {
            size: m,
            tile,
            choppiness: ocean.choppiness as f64,
            h0,
            omega,
        }
    }

    /// FFT size M.
    pub fn fft_size(&self) -> usize {
        self.size
    }

    /// Tile side L in metres.
    pub fn tile_size(&self) -> f32 {
        self.tile as f32
    }

    /// h0(k) in the layout of the module header (index a + M b); what a GPU evolution pass
    /// uploads.
    pub fn h0(&self) -> &[Complex32] {
        &self.h0
    }

    /// w(k) = sqrt(g |k|) in the same layout.
    pub fn omega(&self) -> &[f32] {
        &self.omega
    }

    /// h~(k, t) = h0(k) e^{i w t} + conj(h0(-k)) e^{-i w t} for every bin.
    pub fn spectrum(&self, t: f64) -> Vec<Complex64> {
        let m = self.size;
        (0..m * m)
            .map(|idx| {
                let (s, c) = (self.omega[idx] as f64 * t).sin_cos();
                let e = Complex64::new(c, s);
                let h = self.h0[idx];
                let hn = self.h0[negated(idx, m)];
                Complex64::new(h.re as f64, h.im as f64) * e
                    + Complex64::new(hn.re as f64, -hn.im as f64) * e.conj()
            })
            .collect()
    }

    /// The eight real fields at time `t` by four complex inverse FFTs.
    pub fn fields(&self, t: f64) -> OceanFields {
        let m = self.size;
        let dk = TAU / self.tile;
        let ht = self.spectrum(t);
        let mut packed: [Vec<Complex32>; 4] = std::array::from_fn(|_| vec![Complex32::ZERO; m * m]);
        for (idx, &h) in ht.iter().enumerate() {
            let kx = signed(idx % m, m) as f64 * dk;
            let kz = signed(idx / m, m) as f64 * dk;
            let kk = (kx * kx + kz * kz).sqrt();
            if !(kk > 0.0 && kk.is_finite()) {
                continue;
            }
            let ih = Complex64::new(-h.im, h.re);
            let spectra = [
                h,
                ih * kx,
                ih * kz,
                -ih * (kx / kk),
                -ih * (kz / kk),
                h * (kx * kx / kk),
                h * (kz * kz / kk),
                h * (kx * kz / kk),
            ];
            for (p, out) in packed.iter_mut().enumerate() {
                // Field pair (2p, 2p + 1) as f_a + i f_b: both fields are real, so the
                // inverse transform returns f_a in the real and f_b in the imaginary part.
                let (fa, fb) = (spectra[2 * p], spectra[2 * p + 1]);
                let z = fa + Complex64::new(-fb.im, fb.re);
                out[idx] = Complex32::new(z.re as f32, z.im as f32);
            }
        }
        let fft = FftPlanner::<f32>::new().plan_fft_inverse(m);
        let mut scratch = vec![Complex32::ZERO; fft.get_inplace_scratch_len()];
        let mut transposed = vec![Complex32::ZERO; m * m];
        let mut samples = vec![[0.0f32; 8]; m * m];
        for (p, data) in packed.iter_mut().enumerate() {
            inverse_fft_2d(data, &mut transposed, m, fft.as_ref(), &mut scratch);
            for (s, z) in samples.iter_mut().zip(data.iter()) {
                s[2 * p] = z.re;
                s[2 * p + 1] = z.im;
            }
        }
        OceanFields {
            size: m,
            tile: self.tile,
            samples,
        }
    }

    /// The water grid of `water` at time `t` (seconds, already including `water.time`).
    pub fn grid(&self, water: &Water, t: f64) -> WaterGrid {
        let fields = self.fields(t);
        let chop = self.choppiness;
        build_grid(water, |p| fields.sample(p.x, p.y).surface(chop))
    }
}

/// In-place 2-D inverse FFT of the row-major `m x m` array `data`: rows, then columns through
/// a transpose.
fn inverse_fft_2d(
    data: &mut [Complex32],
    transposed: &mut [Complex32],
    m: usize,
    fft: &dyn Fft<f32>,
    scratch: &mut [Complex32],
) {
    fft.process_with_scratch(data, scratch);
    transpose(data, transposed, m);
    fft.process_with_scratch(transposed, scratch);
    transpose(transposed, data, m);
}

fn transpose(src: &[Complex32], dst: &mut [Complex32], m: usize) {
    for b in 0..m {
        for a in 0..m {
            dst[b + m * a] = src[a + m * b];
        }
    }
}

/// The eight ocean fields on the M x M samples of one tile at one time.
#[derive(Clone, Debug)]
pub struct OceanFields {
    size: usize,
    tile: f64,
    /// Per sample: h, dh/dx, dh/dz, Dx, Dz, dDx/dx, dDz/dz, dDx/dz.
    samples: Vec<[f32; 8]>,
}

/// The ocean fields at one point.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FieldSample {
    /// Height above the mean, metres.
    pub height: f32,
    /// (dh/dx, dh/dz).
    pub slope: Vec2,
    /// Tessendorf's D = (Dx, Dz); the surface moves by -choppiness * D.
    pub displacement: Vec2,
    /// (dDx/dx, dDz/dz, dDx/dz = dDz/dx).
    pub displacement_derivatives: Vec3,
}

impl FieldSample {
    fn from_array(f: [f32; 8]) -> Self {
        Self {
            height: f[0],
            slope: Vec2::new(f[1], f[2]),
            displacement: Vec2::new(f[3], f[4]),
            displacement_derivatives: Vec3::new(f[5], f[6], f[7]),
        }
    }

    /// The surface displacement and Jacobian-correct normal for `choppiness` lambda.
    pub fn surface(&self, choppiness: f64) -> SurfaceSample {
        let l = choppiness;
        let d = self.displacement.as_dvec2();
        let dd = self.displacement_derivatives.as_dvec3();
        let slope = self.slope.as_dvec2();
        let tx = DVec3::new(1.0 - l * dd.x, slope.x, -l * dd.z);
        let tz = DVec3::new(-l * dd.z, slope.y, 1.0 - l * dd.y);
        SurfaceSample {
            displacement: DVec3::new(-l * d.x, self.height as f64, -l * d.y),
            normal: surface_normal(tx, tz),
        }
    }

    /// Jacobian determinant of the horizontal map x0 -> x0 - lambda D; below 0 the surface
    /// folds (Tessendorf's foam and breaking indicator).
    pub fn jacobian(&self, choppiness: f32) -> f32 {
        let dd = self.displacement_derivatives * choppiness;
        (1.0 - dd.x) * (1.0 - dd.y) - dd.z * dd.z
    }
}

impl OceanFields {
    pub fn fft_size(&self) -> usize {
        self.size
    }

    /// The fields at sample (a, b), i.e. world (a L / M, b L / M) modulo the tile.
    pub fn at(&self, a: usize, b: usize) -> FieldSample {
        let m = self.size;
        FieldSample::from_array(self.samples[a % m + m * (b % m)])
    }

    /// The fields at world (x, z) by bilinear interpolation of the periodic samples.
    pub fn sample(&self, x: f64, z: f64) -> FieldSample {
        let m = self.size;
        let per_metre = m as f64 / self.tile;
        let split = |u: f64| {
            let f = u.floor();
            let a0 = (f as i64).rem_euclid(m as i64) as usize;
            (a0, (a0 + 1) % m, (u - f) as f32)
        };
        let (a0, a1, fa) = split(x * per_metre);
        let (b0, b1, fb) = split(z * per_metre);
        let s = |a: usize, b: usize| self.samples[a + m * b];
        let (s00, s10, s01, s11) = (s(a0, b0), s(a1, b0), s(a0, b1), s(a1, b1));
        let f = std::array::from_fn(|i| {
            let lo = s00[i] + (s10[i] - s00[i]) * fa;
            let hi = s01[i] + (s11[i] - s01[i]) * fa;
            lo + (hi - lo) * fb
        });
        FieldSample::from_array(f)
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec2;

    use super::*;
    use crate::scene::{Spectrum, SurfaceKind};
    use crate::water::{GRAVITY, generate};

    fn ocean(spectrum: Spectrum, seed: u64, tile: f32, choppiness: f32) -> FftOcean {
        FftOcean {
            wind_speed: 6.0,
            wind_direction_deg: 35.0,
            seed,
            choppiness,
            spectrum,
            tile_size: tile,
            amplitude_scale: 1.0,
        }
    }

    const JONSWAP: Spectrum = Spectrum::Jonswap {
        gamma: 3.3,
        fetch: 5000.0,
    };

    fn water_over(o: FftOcean, center: Vec2, size: f32, resolution: u32) -> Water {
        Water {
            ripples: Vec::new(),
            height: -0.5,
            center,
            size: Vec2::splat(size),
            resolution,
            ior: Vec3::splat(1.333),
            surface: SurfaceKind::Fft(o),
            time: 0.0,
        }
    }

    /// The fields evaluated by a direct (slow) sum over the bins, in f64, with h~(k, t)
    /// rebuilt here from h0 by Tessendorf's formula so that the FFT path is checked against an
    /// independent evaluation.
    struct Dft {
        bins: Vec<(DVec2, Complex64)>,
        choppiness: f64,
    }

    impl Dft {
        fn new(tile: &OceanTile, t: f64) -> Self {
            let m = tile.fft_size();
            let dk = TAU / tile.tile_size() as f64;
            let h0 = |n: i64, mm: i64| {
                let z = tile.h0()
                    [n.rem_euclid(m as i64) as usize + m * mm.rem_euclid(m as i64) as usize];
                Complex64::new(z.re as f64, z.im as f64)
            };
            let mut bins = Vec::new();
            for mm in -(m as i64) / 2..(m as i64) / 2 {
                for n in -(m as i64) / 2..(m as i64) / 2 {
                    let k = DVec2::new(n as f64, mm as f64) * dk;
                    let w = (GRAVITY * k.length()).sqrt();
                    let e = Complex64::new((w * t).cos(), (w * t).sin());
                    bins.push((k, h0(n, mm) * e + h0(-n, -mm).conj() * e.conj()));
                }
            }
            Self {
                bins,
                choppiness: tile.choppiness,
            }
        }

        /// (h, dh/dx, dh/dz, Dx, Dz) at world `x`.
        fn eval(&self, x: DVec2) -> [f64; 5] {
            let mut f = [Complex64::ZERO; 5];
            for &(k, h) in &self.bins {
                let kk = k.length();
                if kk == 0.0 {
                    continue;
                }
                let e = Complex64::new(k.dot(x).cos(), k.dot(x).sin()) * h;
                let ie = Complex64::new(-e.im, e.re);
                f[0] += e;
                f[1] += ie * k.x;
                f[2] += ie * k.y;
                f[3] += -ie * (k.x / kk);
                f[4] += -ie * (k.y / kk);
            }
            f.map(|z| z.re)
        }

        fn position(&self, x0: DVec2) -> DVec3 {
            let f = self.eval(x0);
            DVec3::new(
                x0.x - self.choppiness * f[3],
                f[0],
                x0.y - self.choppiness * f[4],
            )
        }
    }

    #[test]
    fn fft_size_follows_grid_spacing() {
        let o = ocean(Spectrum::Phillips, 1, 50.0, 1.0);
        let size = |res: u32, water_size: f32| {
            fft_size_for(&water_over(o, Vec2::ZERO, water_size, res), &o)
        };
        assert_eq!(size(128, 50.0), 128);
        assert_eq!(size(129, 50.0), 128);
        assert_eq!(size(128, 20.0), 512);
        assert_eq!(size(128, 200.0), 32);
        assert_eq!(size(2, 50.0), 16);
        assert_eq!(size(5000, 50.0), 512);
        assert_eq!(OceanTile::new(&o, 100).fft_size(), 128);
        assert_eq!(OceanTile::new(&o, 0).fft_size(), 16);
    }

    #[test]
    fn fft_fields_match_direct_dft() {
        for spectrum in [Spectrum::Phillips, JONSWAP] {
            let tile = OceanTile::new(&ocean(spectrum, 9, 30.0, 1.0), 32);
            let t = 2.3;
            let fields = tile.fields(t);
            let dft = Dft::new(&tile, t);
            let scale = (0..32 * 32)
                .map(|i| fields.at(i % 32, i / 32).height.abs())
                .fold(0.0f32, f32::max);
            assert!(scale > 0.05, "the test ocean must have waves");
            for (a, b) in [(0, 0), (3, 17), (31, 5), (16, 16), (9, 30)] {
                let x = DVec2::new(a as f64, b as f64) * (30.0 / 32.0);
                let want = dft.eval(x);
                let s = fields.at(a, b);
                let got = [
                    s.height,
                    s.slope.x,
                    s.slope.y,
                    s.displacement.x,
                    s.displacement.y,
                ];
                for (g, w) in got.iter().zip(want) {
                    assert!(
                        (*g as f64 - w).abs() < 1e-5,
                        "{spectrum:?} at ({a}, {b}): {got:?} vs {want:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn generated_grid_matches_continuous_surface_and_its_normals() {
        // A grid over exactly one tile, anchored at the origin, with M + 1 vertices per side:
        // vertex (i, j) sits on FFT sample (i, j), so no interpolation is involved.
        let (l, m) = (30.0f32, 32usize);
        let o = ocean(JONSWAP, 4, l, 1.3);
        let w = water_over(o, Vec2::splat(l / 2.0), l, m as u32 + 1);
        let t = 0.9;
        let g = generate(&w, t as f32);
        let dft = Dft::new(&OceanTile::new(&o, m), t);
        let e = 1e-4;
        let mut max_horizontal: f64 = 0.0;
        for (i, j) in [
            (0, 0),
            (5, 7),
            (17, 2),
            (31, 31),
            (12, 25),
            (32, 32),
            (8, 16),
        ] {
            let x0 = DVec2::new(i as f64, j as f64) * (l as f64 / m as f64);
            let v = i + (m + 1) * j;
            let want = dft.position(x0) + DVec3::new(0.0, -0.5, 0.0);
            assert!(
                (g.positions[v].as_dvec3() - want).length() < 1e-4,
                "vertex ({i}, {j})"
            );
            max_horizontal = max_horizontal.max((want.x - x0.x).abs());
            let tx =
                (dft.position(x0 + DVec2::X * e) - dft.position(x0 - DVec2::X * e)) / (2.0 * e);
            let tz =
                (dft.position(x0 + DVec2::Y * e) - dft.position(x0 - DVec2::Y * e)) / (2.0 * e);
            let fd = tz.cross(tx).normalize();
            let n = g.normals[v].as_dvec3();
            assert!(
                n.dot(fd) > (1e-3f64).cos(),
                "vertex ({i}, {j}): {n} vs {fd}"
            );
        }
        assert!(
            max_horizontal > 0.02,
            "the choppy test ocean must move vertices sideways"
        );
    }

    #[test]
    fn tiles_periodically_and_is_deterministic_per_seed() {
        // Two tiles, offset from the sample lattice so vertices interpolate; vertices 32
        // apart are exactly one tile apart.
        let l = 40.0;
        let o = ocean(Spectrum::Phillips, 3, l, 0.8);
        let w = water_over(o, Vec2::new(l + 0.37, l - 1.1), 2.0 * l, 65);
        let g = generate(&w, 1.5);
        let p = |i: usize, j: usize| g.positions[i + 65 * j];
        for j in (0..33).step_by(4) {
            for i in (0..33).step_by(3) {
                assert!((p(i + 32, j) - p(i, j) - Vec3::new(l, 0.0, 0.0)).length() < 1e-4);
                assert!((p(i, j + 32) - p(i, j) - Vec3::new(0.0, 0.0, l)).length() < 1e-4);
                assert!((g.normals[i + 32 + 65 * j] - g.normals[i + 65 * j]).length() < 1e-5);
            }
        }
        assert_eq!(g, generate(&w, 1.5));
        let other = generate(
            &water_over(FftOcean { seed: 4, ..o }, w.center, w.size.x, 65),
            1.5,
        );
        let rms = |g: &WaterGrid| {
            (g.positions
                .iter()
                .map(|p| ((p.y + 0.5) as f64).powi(2))
                .sum::<f64>()
                / g.positions.len() as f64)
                .sqrt()
        };
        let diff = g
            .positions
            .iter()
            .zip(&other.positions)
            .map(|(a, b)| (a.y - b.y).abs())
            .fold(0.0f32, f32::max);
        assert!(
            rms(&g) > 0.05 && diff as f64 > 0.5 * rms(&g),
            "rms {} diff {diff}",
            rms(&g)
        );
    }

    /// Mean over seeds of the spatial height variance against sum_k Psi(k) dk^2, within four
    /// standard deviations of the estimate (each pair of bins +-k carries an exponentially
    /// distributed |h~|^2, so the variance of the estimate follows from the spectrum).
    fn check_parseval(spectrum: Spectrum, wind: f32, tile: f32, m: usize, seeds: u64) {
        let scale = 1.7f64;
        let base = FftOcean {
            amplitude_scale: scale as f32,
            wind_speed: wind,
            ..ocean(spectrum, 0, tile, 1.0)
        };
        let dk = TAU / tile as f64;
        let (mut expected, mut spread) = (0.0, 0.0);
        for idx in 0..m * m {
            let (n, mm) = (signed(idx % m, m), signed(idx / m, m));
            let nyquist = -(m as i64) / 2;
            if n == nyquist || mm == nyquist {
                continue;
            }
            let k = DVec2::new(n as f64, mm as f64) * dk;
            let psi = |k| directional_spectrum(&base, k) * dk * dk * scale * scale;
            let mu = 0.5 * (psi(k) + psi(-k));
            expected += mu;
            spread += 2.0 * mu * mu;
        }
        let rel_sigma = spread.sqrt() / expected / (seeds as f64).sqrt();
        assert!(
            rel_sigma < 0.012,
            "test too noisy to be meaningful: {rel_sigma}"
        );
        let mean_var = (0..seeds)
            .map(|seed| {
                let fields = OceanTile::new(&FftOcean { seed, ..base }, m).fields(4.1);
                (0..m * m)
                    .map(|i| (fields.at(i % m, i / m).height as f64).powi(2))
                    .sum::<f64>()
                    / (m * m) as f64
            })
            .sum::<f64>()
            / seeds as f64;
        let err = mean_var / expected - 1.0;
        assert!(
            err.abs() < 4.0 * rel_sigma,
            "{spectrum:?}: variance {mean_var} vs {expected} ({err:+.4}, sigma {rel_sigma:.4})"
        );
    }

    #[test]
    fn height_variance_matches_spectrum_energy() {
        check_parseval(Spectrum::Phillips, 2.0, 60.0, 64, 24);
        check_parseval(JONSWAP, 6.0, 120.0, 128, 24);
    }

    #[test]
    fn choppiness_zero_gives_no_horizontal_displacement() {
        let w = water_over(ocean(JONSWAP, 5, 25.0, 0.0), Vec2::new(0.3, 7.0), 18.0, 40);
        let flat = generate(
            &Water {
                surface: SurfaceKind::Flat,
                ..w.clone()
            },
            0.0,
        );
        let g = generate(&w, 2.0);
        for (p, q) in g.positions.iter().zip(&flat.positions) {
            assert_eq!((p.x, p.z), (q.x, q.z));
        }
        assert!(g.positions.iter().any(|p| (p.y + 0.5).abs() > 0.05));
    }

    #[test]
    fn choppy_displacement_moves_points_toward_crests() {
        // With P = x0 - lambda D, the horizontal displacement runs up the height gradient
        // (its correlation with grad h is lambda sum_k |k| |h~|^2 > 0); the sign of
        // Tessendorf's x0 + lambda D would round the crests and sharpen the troughs.
        let fields = OceanTile::new(&ocean(JONSWAP, 2, 40.0, 1.0), 64).fields(0.3);
        let (mut dot, mut norm_d, mut norm_g) = (0.0, 0.0, 0.0);
        for i in 0..64 * 64 {
            let f = fields.at(i % 64, i / 64);
            let d = f.surface(1.0).displacement;
            let g = f.slope.as_dvec2();
            dot += d.x * g.x + d.z * g.y;
            norm_d += d.x * d.x + d.z * d.z;
            norm_g += g.length_squared();
        }
        assert!(
            dot / (norm_d * norm_g).sqrt() > 0.5,
            "{}",
            dot / (norm_d * norm_g).sqrt()
        );
    }

    #[test]
    fn jonswap_waves_travel_downwind() {
        // For h(x - c t) along +x, dh/dt = -c dh/dx: the time derivative anticorrelates with
        // the slope along the wind.
        let o = FftOcean {
            wind_direction_deg: 0.0,
            ..ocean(JONSWAP, 6, 40.0, 0.0)
        };
        let tile = OceanTile::new(&o, 64);
        let (a, b) = (tile.fields(1.0), tile.fields(1.01));
        let (mut dot, mut nt, mut nx) = (0.0f64, 0.0f64, 0.0f64);
        for i in 0..64 * 64 {
            let (fa, fb) = (a.at(i % 64, i / 64), b.at(i % 64, i / 64));
            let dt = (fb.height - fa.height) as f64;
            let dx = fa.slope.x as f64;
            dot += dt * dx;
            nt += dt * dt;
            nx += dx * dx;
        }
        assert!(dot / (nt * nx).sqrt() < -0.5, "{}", dot / (nt * nx).sqrt());
    }

    #[test]
    fn bilinear_sampling_wraps_and_interpolates() {
        let fields = OceanTile::new(&ocean(Spectrum::Phillips, 1, 16.0, 1.0), 16).fields(0.0);
        // Sample spacing is 1 m: x = -0.25 lies between samples 15 (at -1) and 0 of the tile.
        let s = fields.sample(-0.25, 3.0);
        let want = 0.25 * fields.at(15, 3).height + 0.75 * fields.at(0, 3).height;
        assert!((s.height - want).abs() < 1e-6);
        assert_eq!(fields.sample(5.0, 2.0), fields.at(5, 2));
    }
}
