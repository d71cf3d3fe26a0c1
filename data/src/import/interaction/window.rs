//! Cutting a recording into windows of `observed + future` frames, and into its training and
//! validation parts.

/// Seconds per frame.
pub const DT: f32 = 0.1;
/// Share of a recording's frames (from its start) that make the training part.
pub const TRAIN_FRACTION: f64 = 0.8;

/// How a recording is cut into scenes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WindowOptions {
    /// Observed frames, the current one included.
    pub observed: usize,
    /// Future frames after the current one.
    pub future: usize,
    /// Frames between the starts of consecutive windows.
    pub stride: usize,
}

impl WindowOptions {
    /// The INTERACTION benchmark's window: 1 s observed + 3 s future at 10 Hz, a new window every second.
    pub const INTERACTION: WindowOptions = WindowOptions { observed: 10, future: 30, stride: 10 };
    /// WOMD-like: 11 observed + 80 future frames (9.1 s), a new window every second.
    pub const WOMD_LIKE: WindowOptions = WindowOptions { observed: 11, future: 80, stride: 10 };

    pub fn len(&self) -> usize {
        self.observed + self.future
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Window starts (as offsets from the part's first frame) in a part of `frames` frames.
    pub fn starts(&self, frames: usize) -> impl Iterator<Item = usize> + use<> {
        let (len, stride) = (self.len(), self.stride.max(1));
        (0..).map(move |k| k * stride).take_while(move |s| s + len <= frames)
    }
}

/// The first and last frame (inclusive) of the training and validation parts of a recording
/// whose frames run from `first` to `last`.
pub fn split_parts(first: i64, last: i64) -> [(i64, i64); 2] {
    let frames = last - first + 1;
    let train = (frames as f64 * TRAIN_FRACTION).floor() as i64;
    [(first, first + train - 1), (first + train, last)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_fit_inside_their_part() {
        let w = WindowOptions::INTERACTION;
        assert_eq!(w.starts(39).count(), 0);
        assert_eq!(w.starts(40).collect::<Vec<_>>(), [0]);
        assert_eq!(w.starts(59).count(), 2);
        assert_eq!(split_parts(1, 100), [(1, 80), (81, 100)]);
    }
}
