//! Binary muscle-activation patterns: bit `i` is muscle `i` in action order, the first half one
//! leg (the runner's right leg, muscles 0-8) and the second half the other.

use anyhow::{Result, bail};
use std::fmt;

/// The runner's pattern width: 9 muscles per leg, two legs.
pub const RUNNER_WIDTH: usize = 18;
/// The widest pattern a `u32` holds.
pub const MAX_WIDTH: usize = 32;

/// A binary excitation pattern of `width` muscles (`width` even: two legs of `width / 2`).
///
/// The text form is the paper's: one character per muscle, character `i` = muscle `i`.
/// ```
/// use musclepat::harvest::Pattern;
/// let p: Pattern = "110100001101001110".parse().unwrap(); // the paper's pattern 1
/// assert_eq!(p.mirror().to_string(), "101001110110100001"); // ... whose mirror is its pattern 5
/// assert_eq!(p.canonical(), p.mirror().canonical());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Pattern {
    width: u8,
    bits: u32,
}

impl Pattern {
    /// A pattern from its bits (bit `i` = muscle `i`); `width` must be even and at most 32, and
    /// no bit at or above `width` may be set.
    pub fn new(bits: u32, width: usize) -> Result<Self> {
        if width == 0 || !width.is_multiple_of(2) || width > MAX_WIDTH {
            bail!("pattern width {width}: must be even, between 2 and {MAX_WIDTH}");
        }
        if width < 32 && bits >> width != 0 {
            bail!("pattern bits {bits:#x} do not fit in {width} muscles");
        }
        Ok(Self { width: width as u8, bits })
    }

    /// The bits (bit `i` = muscle `i`).
    pub fn bits(&self) -> u32 {
        self.bits
    }

    /// Number of muscles.
    pub fn width(&self) -> usize {
        self.width as usize
    }

    /// Muscles per leg.
    pub fn per_leg(&self) -> usize {
        self.width() / 2
    }

    /// Whether muscle `i` is on.
    pub fn get(&self, i: usize) -> bool {
        i < self.width() && self.bits >> i & 1 == 1
    }

    /// Number of active muscles.
    pub fn active(&self) -> u32 {
        self.bits.count_ones()
    }

    fn half_mask(&self) -> u32 {
        (1u32 << self.per_leg()) - 1
    }

    /// The two legs' halves: (muscles `0..w/2`, muscles `w/2..w`), each as `w/2` bits.
    pub fn legs(&self) -> (u32, u32) {
        let n = self.per_leg();
        (self.bits & self.half_mask(), (self.bits >> n) & self.half_mask())
    }

    /// A pattern from two leg halves.
    pub fn from_legs(first: u32, second: u32, per_leg: usize) -> Result<Self> {
        let mask = (1u64 << per_leg) - 1;
        if u64::from(first) > mask || u64::from(second) > mask {
            bail!("leg halves {first:#x}, {second:#x} do not fit in {per_leg} muscles");
        }
        Self::new(first | (second << per_leg), 2 * per_leg)
    }

    /// The same pattern with the legs swapped.
    pub fn mirror(&self) -> Self {
        let (a, b) = self.legs();
        Self {
            width: self.width,
            bits: b | (a << self.per_leg()),
        }
    }

    /// The representative of `{self, self.mirror()}`: the one with the smaller bits.
    pub fn canonical(&self) -> Self {
        (*self).min(self.mirror())
    }

    /// As excitations: 1.0 for active muscles, 0.0 otherwise.
    pub fn excitations(&self) -> Vec<f32> {
        (0..self.width()).map(|i| if self.get(i) { 1.0 } else { 0.0 }).collect()
    }

    /// Parse the text form, expecting `width` characters.
    pub fn parse_width(text: &str, width: usize) -> Result<Self> {
        let p: Pattern = text.parse()?;
        if p.width() != width {
            bail!("pattern {text:?} has {} muscles, expected {width}", p.width());
        }
        Ok(p)
    }
}

/// Index of the pattern of `set` nearest to `p` in Hamming distance (the first of equals, so
/// in a frequency-ordered set the more frequent one), with that distance; None for an empty set.
///
/// ```
/// use musclepat::harvest::{Pattern, nearest};
/// let set: Vec<Pattern> = ["1100", "0011"].iter().map(|s| s.parse().unwrap()).collect();
/// assert_eq!(nearest(&set, "1110".parse().unwrap()), Some((0, 1)));
/// ```
pub fn nearest(set: &[Pattern], p: Pattern) -> Option<(usize, u32)> {
    set.iter()
        .enumerate()
        .map(|(i, q)| (i, (q.bits ^ p.bits).count_ones()))
        .min_by_key(|&(i, d)| (d, i))
}

/// Binarize excitations: muscle `i` is on when `excitations[i] > threshold`. NaN, an odd length
/// or more than 32 muscles are errors.
///
/// ```
/// use musclepat::harvest::binarize;
/// let p = binarize(&[0.9, 0.1, 0.6, 0.4], 0.5).unwrap();
/// assert_eq!(p.to_string(), "1010");
/// ```
pub fn binarize(excitations: &[f32], threshold: f32) -> Result<Pattern> {
    if !(threshold > 0.0 && threshold < 1.0) {
        bail!("binarize threshold {threshold}: must lie strictly between 0 and 1");
    }
    let mut bits = 0u32;
    for (i, &x) in excitations.iter().enumerate() {
        if x.is_nan() {
            bail!("excitation {i} is NaN");
        }
        if i < MAX_WIDTH && x > threshold {
            bits |= 1 << i;
        }
    }
    Pattern::new(bits, excitations.len()).map_err(|e| anyhow::anyhow!("cannot binarize {} excitations: {e}", excitations.len()))
}

impl fmt::Display for Pattern {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for i in 0..self.width() {
            f.write_str(if self.get(i) { "1" } else { "0" })?;
        }
        Ok(())
    }
}

impl std::str::FromStr for Pattern {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> Result<Self> {
        let mut bits = 0u32;
        for (i, c) in s.chars().enumerate() {
            match c {
                '0' => {}
                '1' if i < MAX_WIDTH => bits |= 1 << i,
                '1' => {}
                _ => bail!("pattern {s:?}: character {i} is {c:?}, expected 0 or 1"),
            }
        }
        Pattern::new(bits, s.chars().count()).map_err(|e| anyhow::anyhow!("pattern {s:?}: {e}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_round_trip_and_paper_mirrors() {
        let p1: Pattern = "110100001101001110".parse().unwrap();
        let p5: Pattern = "101001110110100001".parse().unwrap();
        assert_eq!(p1.to_string(), "110100001101001110");
        assert_eq!(p1.mirror(), p5);
        assert_eq!(p5.mirror(), p1);
        assert_eq!(p1.canonical(), p5.canonical());
        assert!(p1.get(0) && p1.get(1) && !p1.get(2));
        assert_eq!(p1.active(), 9);
        let (r, l) = p1.legs();
        assert_eq!(Pattern::from_legs(r, l, 9).unwrap(), p1);
    }

    #[test]
    fn bad_text_and_widths_are_errors() {
        assert!("1102".parse::<Pattern>().unwrap_err().to_string().contains("character 3"));
        assert!("101".parse::<Pattern>().is_err(), "odd width");
        assert!(Pattern::parse_width("1010", 18).unwrap_err().to_string().contains("expected 18"));
        assert!(binarize(&[0.1, f32::NAN], 0.5).unwrap_err().to_string().contains("NaN"));
        assert!(binarize(&[0.1; 34], 0.5).is_err());
        assert!(binarize(&[0.1, 0.2], 1.5).is_err());
        assert!(Pattern::new(0b100, 2).is_err());
    }
}
