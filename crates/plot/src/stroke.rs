//! Pixel geometry for drawing thick (and dashed) polylines cleanly.
//!
//! plotters draws paths wider than 1 px by polygonizing them with miter
//! joins, which turns sharp reversals (chattering torques, min/max
//! decimated series) into long spikes and fill gaps. Instead, the figures
//! stroke a path with a square brush: the 1 px path (which plotters draws
//! as plain line segments, no joins) is drawn `w × w` times at pixel
//! offsets. This module computes those 1 px paths.

/// A pixel coordinate `(x, y)`.
pub(crate) type Px = (i32, i32);

/// The 1 px paths that together stroke `path` with a `width` px square
/// brush, dashed (`on`, `off` pixel lengths along the path) if `dash` is
/// given. A single pixel (or a path that collapses to one) becomes a short
/// horizontal tick so that it stays visible.
pub(crate) fn brush_paths(path: &[Px], width: u32, dash: Option<(f64, f64)>) -> Vec<Vec<Px>> {
    let mut pixels: Vec<Px> = Vec::with_capacity(path.len());
    for &p in path {
        if pixels.last() != Some(&p) {
            pixels.push(p);
        }
    }
    let pieces = match (pixels.len(), dash) {
        (0, _) => return Vec::new(),
        (1, _) => {
            let (x, y) = pixels[0];
            vec![vec![(x - 1, y), (x + 1, y)]]
        }
        (_, Some((on, off))) => dashes(&pixels, on, off),
        (_, None) => vec![pixels],
    };
    let w = i32::try_from(width.clamp(1, 8)).unwrap_or(1);
    let lo = -(w - 1) / 2;
    let mut out = Vec::with_capacity(pieces.len() * (w * w) as usize);
    for piece in &pieces {
        for dx in lo..lo + w {
            for dy in lo..lo + w {
                out.push(piece.iter().map(|&(x, y)| (x + dx, y + dy)).collect());
            }
        }
    }
    out
}

/// Splits a pixel polyline into dashes of length `on` separated by gaps of
/// length `off` (pixels along the path; the pattern continues across
/// vertices). Every dash has at least two points.
pub(crate) fn dashes(path: &[Px], on: f64, off: f64) -> Vec<Vec<Px>> {
    let mut out = Vec::new();
    let Some(&first) = path.first() else {
        return out;
    };
    if on.is_nan() || on <= 0.0 {
        return out;
    }
    let off = if off.is_finite() { off.max(0.0) } else { 0.0 };
    let to_px = |p: (f64, f64)| (p.0.round() as i32, p.1.round() as i32);
    let push = |dash: Vec<Px>, out: &mut Vec<Vec<Px>>| {
        if dash.len() > 1 {
            out.push(dash);
        }
    };
    let mut start = (f64::from(first.0), f64::from(first.1));
    let mut solid = true;
    let mut used = 0.0; // length already used of the current dash or gap
    let mut current = vec![first];
    for &end in &path[1..] {
        let end = (f64::from(end.0), f64::from(end.1));
        loop {
            let (dx, dy) = (end.0 - start.0, end.1 - start.1);
            let d = dx.hypot(dy);
            if d <= 0.0 {
                break;
            }
            let left = if solid { on } else { off } - used;
            if left < d {
                let t = left.max(0.0) / d;
                start = (start.0 + dx * t, start.1 + dy * t);
                if solid {
                    current.push(to_px(start));
                    push(std::mem::take(&mut current), &mut out);
                } else {
                    current = vec![to_px(start)];
                }
                solid = !solid;
                used = 0.0;
            } else {
                start = end;
                used += d;
                if solid {
                    current.push(to_px(end));
                }
                break;
            }
        }
    }
    if solid {
        push(current, &mut out);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dashes_follow_the_path() {
        assert_eq!(dashes(&[(0, 0), (30, 0)], 10.0, 5.0), vec![vec![(0, 0), (10, 0)], vec![(15, 0), (25, 0)]]);
        assert_eq!(
            dashes(&[(0, 0), (32, 0)], 10.0, 5.0),
            vec![vec![(0, 0), (10, 0)], vec![(15, 0), (25, 0)], vec![(30, 0), (32, 0)]]
        );
        // The pattern continues around a corner.
        let d = dashes(&[(0, 0), (6, 0), (6, 10)], 10.0, 5.0);
        assert_eq!(d[0], vec![(0, 0), (6, 0), (6, 4)]);
        assert!(dashes(&[], 10.0, 5.0).is_empty());
        assert!(dashes(&[(1, 1)], 10.0, 5.0).is_empty());
        assert!(dashes(&[(0, 0), (9, 0)], 0.0, 5.0).is_empty());
    }

    #[test]
    fn brush_offsets_cover_the_width() {
        let p = brush_paths(&[(10, 10), (10, 10), (20, 10)], 2, None);
        assert_eq!(p.len(), 4);
        assert!(p.contains(&vec![(10, 10), (20, 10)]));
        assert!(p.contains(&vec![(11, 11), (21, 11)]));
        assert_eq!(brush_paths(&[(0, 0), (5, 5)], 1, None).len(), 1);
        assert_eq!(brush_paths(&[(3, 4)], 1, None), vec![vec![(2, 4), (4, 4)]]);
        assert!(brush_paths(&[], 2, None).is_empty());
        // Two dashes, four brush passes each.
        assert_eq!(brush_paths(&[(0, 0), (30, 0)], 2, Some((10.0, 5.0))).len(), 8);
    }
}
