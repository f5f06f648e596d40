//! The inputs: seeded noise with fireflies (as splatted caustics look) over the guide a pinhole
//! camera sees of a ground plane and a sphere on it (depth edges, turning normals, sky, odd
//! background depths), and the check that the guide has every feature.

use caustics_core::image::{Image, ImageRgb};
use caustics_core::rng::Pcg32;
use caustics_denoise::Guide;
use glam::Vec3;

/// Vertical field of view of the test camera.
pub const FOV_Y_DEG: f32 = 50.0;
const PLANE_Y: f32 = -1.0;
const SPHERE_CENTRE: Vec3 = Vec3::new(0.35, -0.2, -3.2);
const SPHERE_RADIUS: f32 = 0.8;

/// The guide a pinhole camera at the origin looking down -z sees of the plane `y = PLANE_Y`
/// and the sphere, `width x height` pixels whose centres sit at `((x + 0.5) * scale,
/// (y + 0.5) * scale)` in an image of `full_width x full_height` pixels: scale 1 for the full
/// resolution, 2 for the half resolution (whose last texel may reach past an odd border).
pub fn scene_guide(full_width: u32, full_height: u32, scale: f32) -> Guide {
    let width = (full_width as f32 / scale).ceil() as u32;
    let height = (full_height as f32 / scale).ceil() as u32;
    let tan = (FOV_Y_DEG.to_radians() / 2.0).tan();
    let aspect = full_width as f32 / full_height as f32;
    let mut g = Guide {
        depth: Image::new(width, height, f32::INFINITY),
        normal: Image::new(width, height, Vec3::Z),
        position: Image::new(width, height, Vec3::ZERO),
    };
    for y in 0..height {
        for x in 0..width {
            let sx = (x as f32 + 0.5) * scale / full_width as f32;
            let sy = (y as f32 + 0.5) * scale / full_height as f32;
            let d = Vec3::new(
                (2.0 * sx - 1.0) * aspect * tan,
                (1.0 - 2.0 * sy) * tan,
                -1.0,
            )
            .normalize();
            let mut best: Option<(f32, Vec3)> = None;
            if d.y < 0.0 {
                best = Some(((PLANE_Y / d.y), Vec3::Y));
            }
            // Ray-sphere, nearest root.
            let b = d.dot(SPHERE_CENTRE);
            let disc = b * b - SPHERE_CENTRE.length_squared() + SPHERE_RADIUS * SPHERE_RADIUS;
            if disc >= 0.0 {
                let t = b - disc.sqrt();
                if t > 0.0 && best.is_none_or(|(tb, _)| t < tb) {
                    best = Some((t, ((d * t - SPHERE_CENTRE) / SPHERE_RADIUS).normalize()));
                }
            }
            if let Some((t, n)) = best {
                let p = d * t;
                *g.depth.get_mut(x, y) = -p.z;
                *g.position.get_mut(x, y) = p;
                *g.normal.get_mut(x, y) = n;
            }
        }
    }
    g
}

/// Marks a few pixels background in the other ways the CPU accepts (NaN, zero and negative
/// depth), on images large enough to spare them.
pub fn with_odd_background(mut g: Guide, seed: u64) -> Guide {
    if g.width() * g.height() < 16 {
        return g;
    }
    let mut rng = Pcg32::new(seed, 99);
    for z in [f32::NAN, 0.0, -2.0, f32::NEG_INFINITY] {
        let i = rng.next_u32() as usize % g.depth.pixels.len();
        g.depth.pixels[i] = z;
    }
    g
}

#[test]
fn test_guide_has_every_feature() {
    // The comparisons below are only as good as the guide: it must have background, both
    // surfaces, and depth edges that stop the default blur.
    for (w, h) in [(37, 23), (64, 64)] {
        let g = with_odd_background(scene_guide(w, h, 1.0), 0);
        let n = g.depth.pixels.len();
        let background = (0..n).filter(|&i| !g.is_geometry(i)).count();
        let plane = (0..n)
            .filter(|&i| g.is_geometry(i) && g.normal.pixels[i] == Vec3::Y)
            .count();
        let sphere = n - background - plane;
        let mut edges = 0;
        for y in 0..h {
            for x in 1..w {
                let (a, b) = (*g.depth.get(x - 1, y), *g.depth.get(x, y));
                if a.is_finite() && b.is_finite() && a > 0.0 && (b - a).abs() / a > 0.1 {
                    edges += 1;
                }
            }
        }
        assert!(
            background >= n / 10 && plane >= n / 10 && sphere >= n / 20 && edges >= 4,
            "{w}x{h}: {background} background, {plane} plane, {sphere} sphere pixels, {edges} \
             depth edges"
        );
    }
}

/// Seeded noise in [0.05, 2.05) per channel, with fireflies (x40) on 3 % of the pixels.
pub fn noisy(width: u32, height: u32, seed: u64) -> ImageRgb {
    let mut rng = Pcg32::new(seed, 1);
    let mut img = Image::new(width, height, Vec3::ZERO);
    for p in &mut img.pixels {
        let mut c = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 2.0 + 0.05;
        if rng.next_f32() < 0.03 {
            c *= 40.0;
        }
        *p = c;
    }
    img
}

/// Seeded uniform values in [lo, hi) per channel.
pub fn uniform(width: u32, height: u32, lo: f32, hi: f32, seed: u64) -> ImageRgb {
    let mut rng = Pcg32::new(seed, 2);
    let mut img = Image::new(width, height, Vec3::ZERO);
    for p in &mut img.pixels {
        *p = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * (hi - lo) + lo;
    }
    img
}

/// The five combine inputs of one size, seeded.
pub fn combine_images(w: u32, h: u32, seed: u64) -> [ImageRgb; 5] {
    [
        uniform(w, h, 0.0, 3.0, seed),       // direct
        uniform(w, h, 0.02, 0.95, seed + 1), // albedo
        noisy(w, h, seed + 2),               // caustics irradiance
        uniform(w, h, 0.05, 1.0, seed + 3),  // view transmittance
        uniform(w, h, 0.001, 0.2, seed + 4), // volumetric
    ]
}
