//! The panel's GPU-time graph: each rendered frame's GPU span and pass times over the last
//! seconds, so that a change shows as a step and a spike as a spike, not only as the last
//! frame's numbers.
//!
//! Input: per rendered frame, the host time it arrived, its GPU span and its pass times
//! (`GpuRenderer::finish_frame`). Output: [`Series`], the span and the passes that took
//! the most time on average over the window, with their mean and largest value, as points
//! (seconds before the newest frame, milliseconds) for the window to draw.
//!
//! Invariants: a frame older than the window is dropped, and at most [`MAX_FRAMES`] are
//! kept. The parts of a pass (timer scopes named `"<pass>: <part>"`, nested in their pass)
//! are not passes of their own here, so the passes of a frame add up to no more than its
//! span (where passes overlap, to more); what the chosen passes leave of the span is the
//! series [`OTHER`].

use std::collections::VecDeque;

use caustics_gpu::PassTime;

/// The most frames the graph keeps, whatever the window.
pub const MAX_FRAMES: usize = 2000;

/// The name of the series holding the span less the passes drawn.
pub const OTHER: &str = "other passes";

/// The name of the span's series.
pub const SPAN: &str = "frame (GPU span)";

/// One line of the graph.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    pub name: String,
    /// Mean and largest milliseconds over the frames in the window (a frame without the
    /// pass counts 0).
    pub mean: f64,
    pub max: f64,
    /// (seconds before the newest frame, milliseconds), oldest first.
    pub points: Vec<[f64; 2]>,
}

struct Frame {
    at: f64,
    span: f64,
    passes: Vec<(String, f64)>,
}

/// Rendered frames' times over a sliding window of seconds.
pub struct PassHistory {
    window: f64,
    frames: VecDeque<Frame>,
}

/// Whether a timer scope is the part of a pass rather than a pass.
pub fn is_part(name: &str) -> bool {
    name.contains(": ")
}

impl PassHistory {
    /// A history over the last `window` seconds (at least a millisecond).
    pub fn new(window: f64) -> Self {
        Self {
            window: if window.is_finite() {
                window.max(1e-3)
            } else {
                1e-3
            },
            frames: VecDeque::new(),
        }
    }

    /// Frames in the window.
    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    #[cfg(test)]
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Adds the frame that arrived at `at` seconds (any clock that does not run backwards)
    /// with GPU span `span` and pass times `times`; drops the frames that left the window.
    /// A frame whose time or span is not finite is not added.
    pub fn push(&mut self, at: f64, span: f64, times: &[PassTime]) {
        if !at.is_finite() || !span.is_finite() {
            return;
        }
        let mut passes: Vec<(String, f64)> = Vec::new();
        for t in times
            .iter()
            .filter(|t| !is_part(&t.name) && t.milliseconds.is_finite())
        {
            // A pass recorded twice in a frame (a scope per channel) adds up.
            match passes.iter_mut().find(|(n, _)| *n == t.name) {
                Some((_, ms)) => *ms += t.milliseconds,
                None => passes.push((t.name.clone(), t.milliseconds)),
            }
        }
        self.frames.push_back(Frame { at, span, passes });
        while self.frames.len() > MAX_FRAMES
            || self.frames.front().is_some_and(|f| at - f.at > self.window)
        {
            self.frames.pop_front();
        }
    }

    /// The span, then the `n` passes with the largest mean in the window (in the order the
    /// newest frame recorded them, passes it lacks last), then [`OTHER`] when any pass is
    /// left out. Empty without frames.
    pub fn series(&self, n: usize) -> Vec<Series> {
        let Some(newest) = self.frames.back() else {
            return Vec::new();
        };
        let count = self.frames.len() as f64;
        // Every pass name in the window, in the newest frame's order first.
        let mut names: Vec<&str> = newest.passes.iter().map(|(n, _)| n.as_str()).collect();
        for f in &self.frames {
            for (name, _) in &f.passes {
                if !names.contains(&name.as_str()) {
                    names.push(name);
                }
            }
        }
        let ms_of = |f: &Frame, name: &str| {
            f.passes
                .iter()
                .find(|(n, _)| n == name)
                .map_or(0.0, |(_, ms)| *ms)
        };
        let series_of = |name: &str, value: &dyn Fn(&Frame) -> f64| {
            let points: Vec<[f64; 2]> = self
                .frames
                .iter()
                .map(|f| [f.at - newest.at, value(f)])
                .collect();
            Series {
                name: name.to_string(),
                mean: points.iter().map(|p| p[1]).sum::<f64>() / count,
                max: points.iter().map(|p| p[1]).fold(0.0, f64::max),
                points,
            }
        };
        let mut by_mean: Vec<(usize, f64)> = names
            .iter()
            .enumerate()
            .map(|(i, name)| {
                let mean = self.frames.iter().map(|f| ms_of(f, name)).sum::<f64>() / count;
                (i, mean)
            })
            .collect();
        by_mean.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        let mut chosen: Vec<usize> = by_mean.iter().take(n).map(|(i, _)| *i).collect();
        chosen.sort_unstable();
        let mut out = vec![series_of(SPAN, &|f| f.span)];
        out.extend(
            chosen
                .iter()
                .map(|&i| series_of(names[i], &|f| ms_of(f, names[i]))),
        );
        if chosen.len() < names.len() {
            let drawn: Vec<&str> = chosen.iter().map(|&i| names[i]).collect();
            out.push(series_of(OTHER, &|f| {
                let sum: f64 = drawn.iter().map(|name| ms_of(f, name)).sum();
                (f.span - sum).max(0.0)
            }));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn times(list: &[(&str, f64)]) -> Vec<PassTime> {
        list.iter()
            .map(|(n, ms)| PassTime {
                name: n.to_string(),
                milliseconds: *ms,
            })
            .collect()
    }

    #[test]
    fn frames_leave_the_window_and_parts_are_not_passes() {
        let mut h = PassHistory::new(2.0);
        for k in 0..10 {
            let t = f64::from(k) * 0.5;
            h.push(
                t,
                10.0,
                &times(&[
                    ("beams", 4.0 + f64::from(k)),
                    ("beam gather: samples", 3.0),
                    ("sky light", 2.0),
                    ("combine", 0.1),
                ]),
            );
        }
        // 4.5 s is the newest; 2.5 .. 4.5 are within 2 s.
        assert_eq!(h.len(), 5);
        let s = h.series(1);
        let names: Vec<&str> = s.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, [SPAN, "beams", OTHER]);
        let beams = &s[1];
        assert_eq!(beams.points.first(), Some(&[-2.0, 9.0]));
        assert_eq!(beams.points.last(), Some(&[0.0, 13.0]));
        assert!((beams.mean - 11.0).abs() < 1e-12 && beams.max == 13.0);
        // The span less the pass drawn, never below zero.
        assert_eq!(s[2].points.last(), Some(&[0.0, 0.0]));
        assert_eq!(s[2].points.first(), Some(&[-2.0, 1.0]));
    }

    #[test]
    fn the_largest_passes_are_drawn_in_recording_order_and_repeats_add() {
        let mut h = PassHistory::new(5.0);
        h.push(
            0.0,
            9.0,
            &times(&[("a", 1.0), ("b", 3.0), ("c", 2.0), ("b", 1.0)]),
        );
        h.push(1.0, 9.0, &times(&[("c", 2.0), ("d", 5.0)]));
        let s = h.series(2);
        let names: Vec<&str> = s.iter().map(|s| s.name.as_str()).collect();
        // Means: a 0.5, b 2.0, c 2.0, d 2.5. d, then c over b (a tie, and c is the newest
        // frame's), drawn in the newest frame's order.
        assert_eq!(names, [SPAN, "c", "d", OTHER]);
        let every = h.series(10);
        assert_eq!(
            every.len(),
            5,
            "the span and four passes, nothing left over"
        );
        assert_eq!(every[4].name, "b");
        assert_eq!(every[4].points, vec![[-1.0, 4.0], [0.0, 0.0]]);
    }

    #[test]
    fn non_finite_frames_are_skipped_and_the_frame_count_is_bounded() {
        let mut h = PassHistory::new(f64::INFINITY);
        h.push(f64::NAN, 1.0, &[]);
        h.push(0.0, f64::INFINITY, &[]);
        assert!(h.is_empty() && h.series(3).is_empty());
        let mut h = PassHistory::new(1e9);
        for k in 0..(MAX_FRAMES + 10) {
            h.push(k as f64, 1.0, &times(&[("a", 0.5)]));
        }
        assert_eq!(h.len(), MAX_FRAMES);
    }
}
