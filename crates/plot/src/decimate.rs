//! Min/max decimation of long time series.

/// One continuous polyline (no non-finite points inside).
pub(crate) type Segment = Vec<(f64, f64)>;

/// Reduces `(t[i], y[i])` to at most about `max_points` points, keeping the
/// minimum and maximum of every bucket (so saturation plateaus and spikes
/// survive), and splits the result into segments at non-finite samples
/// (NaN/inf in either coordinate), which are dropped.
pub(crate) fn decimate(t: &[f64], y: &[f64], max_points: usize) -> Vec<Segment> {
    let n = t.len().min(y.len());
    let finite = |i: usize| t[i].is_finite() && y[i].is_finite();
    let mut segments = Vec::new();
    let mut current: Segment = Vec::new();
    let flush = |current: &mut Segment, segments: &mut Vec<Segment>| {
        if !current.is_empty() {
            segments.push(std::mem::take(current));
        }
    };

    let buckets = (max_points / 2).max(1);
    if n <= max_points.max(2) {
        for i in 0..n {
            if finite(i) {
                current.push((t[i], y[i]));
            } else {
                flush(&mut current, &mut segments);
            }
        }
        flush(&mut current, &mut segments);
        return segments;
    }

    let size = n.div_ceil(buckets);
    let mut start = 0;
    while start < n {
        let end = (start + size).min(n);
        let (mut imin, mut imax) = (None::<usize>, None::<usize>);
        for i in start..end {
            if !finite(i) {
                continue;
            }
            if imin.is_none_or(|m| y[i] < y[m]) {
                imin = Some(i);
            }
            if imax.is_none_or(|m| y[i] > y[m]) {
                imax = Some(i);
            }
        }
        for i in start..end {
            if !finite(i) {
                flush(&mut current, &mut segments);
            } else if Some(i) == imin || Some(i) == imax {
                current.push((t[i], y[i]));
            }
        }
        start = end;
    }
    flush(&mut current, &mut segments);
    segments
}

/// Finite min and max over all points of all segments' y values.
pub(crate) fn y_extent<'a>(segments: impl IntoIterator<Item = &'a Segment>) -> Option<(f64, f64)> {
    extent(segments, |p| p.1)
}

/// Finite min and max over all points of all segments' x values.
#[cfg(test)]
pub(crate) fn x_extent<'a>(segments: impl IntoIterator<Item = &'a Segment>) -> Option<(f64, f64)> {
    extent(segments, |p| p.0)
}

fn extent<'a>(segments: impl IntoIterator<Item = &'a Segment>, f: impl Fn(&(f64, f64)) -> f64) -> Option<(f64, f64)> {
    let mut out: Option<(f64, f64)> = None;
    for p in segments.into_iter().flatten() {
        let v = f(p);
        if v.is_finite() {
            out = Some(match out {
                None => (v, v),
                Some((lo, hi)) => (lo.min(v), hi.max(v)),
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_series_is_kept_whole() {
        let t = [0.0, 1.0, 2.0];
        let y = [1.0, 2.0, 3.0];
        assert_eq!(decimate(&t, &y, 2000), vec![vec![(0.0, 1.0), (1.0, 2.0), (2.0, 3.0)]]);
    }

    #[test]
    fn long_series_is_bounded_and_keeps_extremes() {
        let n = 100_000;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.002).collect();
        let mut y: Vec<f64> = t.iter().map(|x| x.sin()).collect();
        y[54_321] = 7.0;
        y[12_345] = -9.0;
        let segs = decimate(&t, &y, 2000);
        assert_eq!(segs.len(), 1);
        assert!(segs[0].len() <= 2000, "{}", segs[0].len());
        assert!(segs[0].len() > 1000);
        assert_eq!(y_extent(&segs), Some((-9.0, 7.0)));
        assert!(segs[0].windows(2).all(|w| w[0].0 < w[1].0));
        let (x0, x1) = x_extent(&segs).unwrap();
        assert!(x0 < 1.0 && x1 > 199.0);
    }

    #[test]
    fn non_finite_values_split_segments() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0];
        let y = [1.0, f64::NAN, 2.0, 3.0, f64::INFINITY];
        assert_eq!(decimate(&t, &y, 100), vec![vec![(0.0, 1.0)], vec![(2.0, 2.0), (3.0, 3.0)]]);
        let t: Vec<f64> = (0..10_000).map(f64::from).collect();
        let mut y = vec![0.5; 10_000];
        y[5000] = f64::NAN;
        let segs = decimate(&t, &y, 200);
        assert_eq!(segs.len(), 2);
        assert!(segs.iter().map(Vec::len).sum::<usize>() <= 200);
    }

    #[test]
    fn all_nan_gives_nothing() {
        let t = [0.0, 1.0];
        let y = [f64::NAN, f64::NAN];
        assert!(decimate(&t, &y, 10).is_empty());
        assert_eq!(y_extent(&decimate(&t, &y, 10)), None);
    }
}
