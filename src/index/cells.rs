//! The index's second candidate source, for queries without close matches
//! (skeletons not in the store, rare poses): every indexed frame's compact
//! code (its directions turned to its hip line, 8 bits per coordinate),
//! grouped into cells of similar poses; a query ranks the cells by their
//! centre's mean chord to it and scans the nearest cells' codes with the
//! same mean chord, taking the best as candidates for the exact rerank.
//!
//! Why this metric: with both poses turned once to their hip line, the
//! weighted mean chord is the search's own distance without its turn
//! search, and it ranks the exhaustive scan's top 10 of a far query within
//! the first 96 of 1M frames where the kd-tree's squared key distance needs
//! 8,320 (`examples/far_depth.rs`, ARCHITECTURE.md "The far half").
//!
//! The code is also the compact copy the rerank ranks by (the distance does
//! not depend on how a stored pose is turned about the up axis).

use crate::descriptor::{DIRECTIONS, Directions, HIP_LINE};
use glam::Vec3;
use rayon::prelude::*;

/// Bytes of one frame's code: `x[16]`, then `y[16]`, then `z[16]`, each
/// coordinate of the hip-turned direction times 127, rounded, as `i8`. A
/// missing direction is all zeros (a unit vector has a coordinate of at
/// least 0.577, so no present one codes to zeros).
pub const CODE_BYTES: usize = 3 * DIRECTIONS;

/// Coordinates of a cell centre (`x[16]`, `y[16]`, `z[16]`, unit scale).
pub const CENTRE: usize = 3 * DIRECTIONS;

const SCALE: f32 = 127.0;

/// The turn about +Y (glam's `from_rotation_y`) that takes a pose's hip
/// line onto +X; 0 when the hip line is vertical or missing.
pub fn hip_turn(d: &Directions) -> f32 {
    let h = d[HIP_LINE];
    // With x' = x cos + z sin and z' = -x sin + z cos, the turn
    // atan2(z, x) takes (x, z) onto +X.
    if h.x * h.x + h.z * h.z > 1e-12 {
        h.z.atan2(h.x)
    } else {
        0.0
    }
}

/// `d` turned about +Y by `theta` (glam's `from_rotation_y`).
pub fn turned(d: &Directions, theta: f32) -> Directions {
    let (s, c) = theta.sin_cos();
    d.map(|v| Vec3::new(v.x * c + v.z * s, v.y, -v.x * s + v.z * c))
}

/// `d` turned by [`hip_turn`].
pub fn hip_turned(d: &Directions) -> Directions {
    turned(d, hip_turn(d))
}

/// The turn past `d`'s hip line that best brings it onto a cell centre
/// (the closed form of [`crate::align::yaw`], the weighted squared chords
/// between the hip-turned query and the centre; the turn that brings the
/// centre onto the query, undone). A query of a rig whose hip line sits
/// 10-30 degrees off the stored rigs' for the same pose is turned to
/// where the stored poses nearest it lie ([`ChordQuery::turned_by`]).
pub fn offset_to_centre(d: &Directions, weights: &[f32; DIRECTIONS], centre: &[f32]) -> f32 {
    let c: Directions = std::array::from_fn(|k| {
        Vec3::new(
            centre[k],
            centre[DIRECTIONS + k],
            centre[2 * DIRECTIONS + k],
        )
    });
    -crate::align::yaw(&hip_turned(d), &c, weights)
}

/// Cells nearest a query at its hip line (and its turns) whose centres
/// [`ChordQuery::toward_nearest`] tries turning it onto. The nearest at
/// the hip line alone (as until 2026-12-25) made a far query's answers
/// hang on which centre came first: on the evaluation's dense store from
/// clip 0 (1,363,232 frames), with its index rebuilt at each cell count,
/// the far half's recall@10 was 1.000 at 1,000 and 1,168 cells, 0.991 at
/// 1,250 and 0.999 at 2,000, but 0.919 at 1,100, 1,300, 1,363, 1,450 and
/// 1,600 (100 queries, seed 1; `examples/cell_counts.rs`). The best of
/// 4 gave 0.977 at 1,363 cells; of 16, 64 or 256, 0.992; and of 16,
/// 0.991-1.000 at every count above. A few dozen turns cost microseconds.
pub const TURN_CANDIDATES: usize = 16;

/// Of `centres`, the one `d` comes nearest once turned onto it by
/// [`offset_to_centre`], as the weighted squared chords left
/// ([`squared_chords`], what that turn minimises) and the turn; `None`
/// for no centres, the first of equals. By the mean chord instead (the
/// cells' order), the far half's recall@10 at 1,363 cells above stayed
/// 0.919: the turn did not change which centre won.
pub fn nearest_turned<'a>(
    d: &Directions,
    weights: &[f32; DIRECTIONS],
    centres: impl IntoIterator<Item = &'a [f32]>,
) -> Option<(f32, f32)> {
    let mut best: Option<(f32, f32)> = None;
    for centre in centres {
        let offset = offset_to_centre(d, weights, centre);
        let score = squared_chords(d, weights, centre, offset);
        if best.is_none_or(|(b, _)| score < b) {
            best = Some((score, offset));
        }
    }
    best
}

/// The weighted squared chords between `d` turned `offset` past its hip
/// line and a centre (unit scale), over the directions `d` has.
pub fn squared_chords(
    d: &Directions,
    weights: &[f32; DIRECTIONS],
    centre: &[f32],
    offset: f32,
) -> f32 {
    let t = turned(d, hip_turn(d) + offset);
    let mut sum = 0.0;
    for (k, v) in t.iter().enumerate() {
        if d[k] != Vec3::ZERO {
            let c = Vec3::new(
                centre[k],
                centre[DIRECTIONS + k],
                centre[2 * DIRECTIONS + k],
            );
            sum += weights[k] * (*v - c).length_squared();
        }
    }
    sum
}

/// The code of a pose (see [`CODE_BYTES`]).
pub fn encode_code(d: &Directions) -> [u8; CODE_BYTES] {
    let t = hip_turned(d);
    let mut out = [0u8; CODE_BYTES];
    for (k, v) in t.iter().enumerate() {
        for (j, x) in v.to_array().into_iter().enumerate() {
            out[j * DIRECTIONS + k] = round_to_i8(x * SCALE) as u8;
        }
    }
    out
}

/// `v.clamp(-127, 127).round()` (half away from zero; 0 for NaN) as an
/// integer. `f32::round` is a call of libm's `roundf` unless SSE4.1 is
/// enabled, and that call was an eighth of the index build's "keys and
/// codes" phase. Here the cast truncates, and `v - t` is exact for
/// `|v| <= 127`.
#[inline(always)]
fn round_to_i8(v: f32) -> i8 {
    let v = v.clamp(-SCALE, SCALE);
    let t = v as i32;
    let frac = v - t as f32;
    let r = if frac >= 0.5 {
        t + 1
    } else if frac <= -0.5 {
        t - 1
    } else {
        t
    };
    r as i8
}

/// The directions of a code (unit vectors, zeros where missing).
pub fn decode_code(c: &[u8]) -> Directions {
    std::array::from_fn(|k| {
        let at = |j: usize| c[j * DIRECTIONS + k] as i8 as f32;
        let v = Vec3::new(at(0), at(1), at(2));
        if v == Vec3::ZERO {
            Vec3::ZERO
        } else {
            v.normalize()
        }
    })
}

/// Cells of similar codes: the index's items are stored cell by cell, cell
/// `c` holding items `offsets[c]..offsets[c + 1]`. Within a cell the items
/// lie in runs of one pattern of present directions, each run in ascending
/// order of its items' radii ([`arrange`]), so that the far scan can
/// skip the start of a run whole ([`LineBound`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Cells {
    /// [`CENTRE`] floats per cell.
    pub centres: Vec<f32>,
    /// Cells + 1 ascending item offsets, the last the item count.
    pub offsets: Vec<u32>,
    /// Cells + 1 ascending run numbers: cell `c`'s runs are
    /// `first_run[c]..first_run[c + 1]`.
    pub first_run: Vec<u32>,
    /// Runs + 1 ascending item offsets: run `j` holds items
    /// `run_starts[j]..run_starts[j + 1]`, within one cell.
    pub run_starts: Vec<u32>,
    /// Each run's pattern: bit `k` set when its items have direction `k`,
    /// or [`MIXED`] for a run of items of any patterns, never skipped.
    pub patterns: Vec<u32>,
}

/// The pattern of a run whose items' patterns differ ([`Cells::patterns`]).
pub const MIXED: u32 = 1 << DIRECTIONS;

/// The radius byte of an item too far from its centre to be told: its
/// run's start is never skipped past it.
pub const FAR_RADIUS: u8 = u8::MAX;

/// Radius bytes per code unit of mean chord ([`radius_byte`]).
const RADIUS_STEPS: f32 = 2.0;

impl Cells {
    /// Cells of `centres` holding items `offsets[c]..offsets[c + 1]` in
    /// any order: one run of [`MIXED`] items a cell.
    pub fn unarranged(centres: Vec<f32>, offsets: Vec<u32>) -> Cells {
        let k = offsets.len().saturating_sub(1);
        Cells {
            centres,
            first_run: (0..=k as u32).collect(),
            run_starts: offsets.clone(),
            patterns: vec![MIXED; k],
            offsets,
        }
    }
    /// The runs of a cell.
    pub fn runs(&self, cell: usize) -> std::ops::Range<usize> {
        self.first_run[cell] as usize..self.first_run[cell + 1] as usize
    }
    /// The items of a run.
    pub fn run_items(&self, run: usize) -> std::ops::Range<usize> {
        self.run_starts[run] as usize..self.run_starts[run + 1] as usize
    }
    /// Whether the runs tile each cell's items ([`Cells::first_run`],
    /// [`Cells::run_starts`]): what a loaded file must hold before a scan
    /// reads them.
    pub fn runs_tile_the_cells(&self) -> bool {
        let (k, r) = (self.len(), self.patterns.len());
        self.first_run.len() == k + 1
            && self.run_starts.len() == r + 1
            && self.first_run.first() == Some(&0)
            && self.first_run.last().map(|&x| x as usize) == Some(r)
            && self.first_run.windows(2).all(|w| w[0] <= w[1])
            && self.run_starts.windows(2).all(|w| w[0] <= w[1])
            && (0..=k).all(|c| self.run_starts[self.first_run[c] as usize] == self.offsets[c])
    }
    pub fn len(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Items in all the cells.
    pub fn item_count(&self) -> usize {
        self.offsets.last().copied().unwrap_or(0) as usize
    }
    pub fn items(&self, cell: usize) -> std::ops::Range<usize> {
        self.offsets[cell] as usize..self.offsets[cell + 1] as usize
    }
    pub fn centre(&self, cell: usize) -> &[f32] {
        &self.centres[cell * CENTRE..(cell + 1) * CENTRE]
    }
}

/// Further turns (degrees) at which a query is scored, besides its own hip
/// turn (past the turn to its nearest cell's centre in the search,
/// [`ChordQuery::toward_nearest`]): two rigs can place the hip joints so
/// that the same pose's hip lines differ by 10-30 degrees, and such
/// answers rank deep at the one turn. Measured at 1M frames over all
/// stored frames (before the turn to the nearest centre), the exact top
/// 10 of 60 queries of skeletons not in the store among the first 400 by
/// the mean chord (`examples/chord_cells.rs`, three query seeds): 22, 26
/// and 4 of 600 answers missed at the hip turn alone, 1, 1 and 2 with
/// these.
pub const TURNS_DEGREES: [f32; TURNS] = [-15.0, 0.0, 15.0];
/// How many turns a query is scored at past its offset (besides its own
/// hip line, [`OWN`]).
pub const TURNS: usize = 3;
// The AVX2 scan reduces the four lines' sums in one go, and the weights'.
const _: () = assert!(TURNS == 3 && LINES == 4);

/// The index of the middle turn (no further turn) in [`TURNS_DEGREES`].
pub const HIP: usize = 1;

/// Lines a query is scored at: the [`TURNS`] turns past its turn to the
/// nearest cell's centre ([`ChordQuery::toward_nearest`]), then its own
/// hip line ([`OWN`]).
pub const LINES: usize = TURNS + 1;

/// The index of the query's own hip line (no turn to a centre) among its
/// [`LINES`]. Following one centre can turn a query wrongly, when that
/// centre is another motion's; scored at its own hip line too, the query
/// keeps the candidates it had before the turn. On a store of 731,536
/// frames of 14 clips' replicas (clips 005, 015, ..., 125 of the grown
/// library) the turn alone lost far recall@10 (0.998 / 1.000 at the hip
/// line, 0.990 / 0.995 turned; docs/benchmarks-extra.md).
pub const OWN: usize = TURNS;

/// Which lines a score takes the lowest over: every one
/// ([`ChordQuery::score`], the far scan's), or the middle turn and the
/// own hip line alone ([`ChordQuery::score_at_hip`]). Plain integers:
/// const generic parameters cannot be enums.
const EVERY_TURN: u8 = 0;
const HIP_TURN: u8 = 1;

/// Whether the line set `SET` takes line `t`.
#[inline(always)]
const fn takes_turn(set: u8, t: usize) -> bool {
    match set {
        HIP_TURN => t == HIP || t == OWN,
        _ => true,
    }
}

/// A [`ChordQuery`] as 8-lane vectors: `q[turn][coordinate][half]` and
/// `w[half]`, each half 8 of the 16 directions.
#[cfg(target_arch = "x86_64")]
struct QueryLanes {
    q: [[[std::arch::x86_64::__m256; 2]; 3]; LINES],
    w: [std::arch::x86_64::__m256; 2],
}

/// A query ready to score codes: its directions at each of its [`LINES`]
/// (turned past its hip line by an offset and by [`TURNS_DEGREES`] from
/// there, then at its hip line itself), in code units, and the direction
/// weights, zero where it has none.
pub struct ChordQuery {
    /// `[line][coordinate][direction]` ([`LINES`]).
    q: [[[f32; DIRECTIONS]; 3]; LINES],
    w: [f32; DIRECTIONS],
}

impl ChordQuery {
    pub fn new(d: &Directions, weights: &[f32; DIRECTIONS]) -> ChordQuery {
        ChordQuery::turned_by(d, weights, 0.0)
    }

    /// The query turned onto the centre it comes nearest once turned, of
    /// the [`TURN_CANDIDATES`] cells nearest it at its hip line
    /// ([`nearest_turned`]), and the cells in order for it: for a rig
    /// whose hip line sits off the stored rigs' for the same pose, the
    /// three turns then straddle the stored poses' own, and the own hip
    /// line ([`OWN`]) is scored besides them. In a
    /// store of 1.36M frames made of 14 clips' 208 replicas, the far
    /// queries' exact top 10 lay 6,400-25,600 deep by the mean chord at
    /// the hip line and its two turns (recall@10 0.86-0.90 for three query
    /// seeds), and within the rounds' reach turned so (1.000, 0.999 and
    /// 1.000; docs/benchmarks-extra.md, "A store dense in near-copies").
    pub fn toward_nearest(
        d: &Directions,
        weights: &[f32; DIRECTIONS],
        cells: &Cells,
    ) -> (ChordQuery, CellOrder) {
        let q = ChordQuery::new(d, weights);
        let mut order = CellOrder::new(&q, cells);
        let near = order.first(TURN_CANDIDATES).to_vec();
        let centres = near.iter().map(|&c| cells.centre(c as usize));
        let Some((_, offset)) = nearest_turned(d, weights, centres) else {
            return (q, order);
        };
        let q = ChordQuery::turned_by(d, weights, offset);
        let order = CellOrder::new(&q, cells);
        (q, order)
    }

    /// The query turned `offset` radians past its hip line, and by
    /// [`TURNS_DEGREES`] from there, and at its hip line ([`OWN`];
    /// [`ChordQuery::new`] at no offset, where that is the middle turn).
    pub fn turned_by(d: &Directions, weights: &[f32; DIRECTIONS], offset: f32) -> ChordQuery {
        let hip = hip_turn(d);
        let mut lines = [hip; LINES];
        for (l, extra) in lines.iter_mut().zip(TURNS_DEGREES) {
            *l = hip + offset + extra.to_radians();
        }
        let mut q = [[[0.0f32; DIRECTIONS]; 3]; LINES];
        for (qt, theta) in q.iter_mut().zip(lines) {
            for (k, v) in turned(d, theta).iter().enumerate() {
                qt[0][k] = v.x * SCALE;
                qt[1][k] = v.y * SCALE;
                qt[2][k] = v.z * SCALE;
            }
        }
        let mut w = *weights;
        for (k, v) in d.iter().enumerate() {
            if *v == Vec3::ZERO {
                w[k] = 0.0;
            }
        }
        ChordQuery { q, w }
    }

    /// The lowest over the turns of the weighted mean chord (in unit
    /// scale) to one code, directions missing on either side left out, as
    /// the distance leaves them out; f32::INFINITY when no direction is on
    /// both sides.
    #[inline(always)]
    pub fn score(&self, c: &[u8]) -> f32 {
        self.score_at::<EVERY_TURN>(c)
    }

    /// [`ChordQuery::score`] at the middle turn (no further turn) and the
    /// own hip line ([`OWN`]) alone: half the chords. The far scan ranked
    /// every code by this first until it scored every line at once, with
    /// its bound (docs/benchmarks-extra.md); `examples/hip_pass.rs`,
    /// `pq_pass.rs` and `ring_bound.rs` measure that first pass.
    #[inline(always)]
    pub fn score_at_hip(&self, c: &[u8]) -> f32 {
        self.score_at::<HIP_TURN>(c)
    }

    /// [`ChordQuery::score`] over the turns of `SET` ([`takes_turn`]).
    #[inline(always)]
    fn score_at<const SET: u8>(&self, c: &[u8]) -> f32 {
        let c: &[u8; CODE_BYTES] = c.try_into().expect("a code");
        let mut num = [0.0f32; LINES];
        let mut den = 0.0f32;
        for k in 0..DIRECTIONS {
            let x = c[k] as i8 as f32;
            let y = c[DIRECTIONS + k] as i8 as f32;
            let z = c[2 * DIRECTIONS + k] as i8 as f32;
            let w = if x * x + y * y + z * z > 0.0 {
                self.w[k]
            } else {
                0.0
            };
            for (t, q) in self.q.iter().enumerate() {
                if takes_turn(SET, t) {
                    let (dx, dy, dz) = (q[0][k] - x, q[1][k] - y, q[2][k] - z);
                    num[t] += w * (dx * dx + dy * dy + dz * dz).sqrt();
                }
            }
            den += w;
        }
        if den > 0.0 {
            let lowest = (0..LINES)
                .filter(|&t| takes_turn(SET, t))
                .map(|t| num[t])
                .fold(f32::INFINITY, f32::min);
            lowest / (den * SCALE)
        } else {
            f32::INFINITY
        }
    }

    /// The mean chord to a cell centre at each line (unit scale, not a
    /// unit vector); f32::INFINITY where no direction has a weight.
    fn centre_turns(&self, centre: &[f32]) -> [f32; LINES] {
        let mut out = [f32::INFINITY; LINES];
        for (o, q) in out.iter_mut().zip(&self.q) {
            let (mut num, mut den) = (0.0f32, 0.0f32);
            for k in 0..DIRECTIONS {
                let (x, y, z) = (
                    centre[k] * SCALE,
                    centre[DIRECTIONS + k] * SCALE,
                    centre[2 * DIRECTIONS + k] * SCALE,
                );
                let (dx, dy, dz) = (q[0][k] - x, q[1][k] - y, q[2][k] - z);
                num += self.w[k] * (dx * dx + dy * dy + dz * dz).sqrt();
                den += self.w[k];
            }
            if den > 0.0 {
                *o = num / (den * SCALE);
            }
        }
        out
    }

    /// The lowest over the turns of the mean chord to a cell centre (unit
    /// scale, not a unit vector).
    pub fn score_centre(&self, centre: &[f32]) -> f32 {
        self.centre_turns(centre)
            .into_iter()
            .fold(f32::INFINITY, f32::min)
    }

    /// [`ChordQuery::score`] of consecutive codes, appended to `out`.
    pub fn score_run(&self, codes: &[u8], out: &mut Vec<f32>) {
        self.score_codes::<EVERY_TURN>(codes.len() / CODE_BYTES, |i| code_at(codes, i), out);
    }

    /// [`ChordQuery::score_at_hip`] of consecutive codes, appended to
    /// `out`.
    pub fn score_run_at_hip(&self, codes: &[u8], out: &mut Vec<f32>) {
        self.score_codes::<HIP_TURN>(codes.len() / CODE_BYTES, |i| code_at(codes, i), out);
    }

    /// The scores at the turns of `SET` of codes `code(0..count)`,
    /// appended to `out`: in AVX2 where the CPU has it.
    #[inline(always)]
    fn score_codes<'c, const SET: u8>(
        &self,
        count: usize,
        code: impl Fn(usize) -> &'c [u8; CODE_BYTES],
        out: &mut Vec<f32>,
    ) {
        #[cfg(target_arch = "x86_64")]
        if avx2_fma() {
            // SAFETY: the CPU has the features the function is built for.
            unsafe { self.score_codes_avx2::<SET>(count, code, out) };
            return;
        }
        self.score_codes_portable::<SET>(count, code, out);
    }

    fn score_codes_portable<'c, const SET: u8>(
        &self,
        count: usize,
        code: impl Fn(usize) -> &'c [u8; CODE_BYTES],
        out: &mut Vec<f32>,
    ) {
        out.extend((0..count).map(|i| self.score_at::<SET>(code(i))));
    }

    #[cfg(test)]
    fn score_run_portable(&self, codes: &[u8], out: &mut Vec<f32>) {
        self.score_codes_portable::<EVERY_TURN>(
            codes.len() / CODE_BYTES,
            |i| code_at(codes, i),
            out,
        );
    }

    #[cfg(test)]
    fn score_run_at_hip_portable(&self, codes: &[u8], out: &mut Vec<f32>) {
        self.score_codes_portable::<HIP_TURN>(codes.len() / CODE_BYTES, |i| code_at(codes, i), out);
    }

    /// [`ChordQuery::score_centre`] of consecutive centres, appended to
    /// `out`.
    pub fn score_centres(&self, centres: &[f32], out: &mut Vec<f32>) {
        #[cfg(target_arch = "x86_64")]
        if avx2_fma() {
            // SAFETY: the CPU has the features the function is built for.
            unsafe { self.score_centres_avx2(centres, out) };
            return;
        }
        out.extend(centres.chunks_exact(CENTRE).map(|c| self.score_centre(c)));
    }

    /// [`ChordQuery::score_codes`] in AVX2: a code's 16 directions are two
    /// vectors of 8 lanes a coordinate. Codes are scored eight at a time: a
    /// code's sums stay in vectors until the block's are reduced together
    /// ([`sum_lanes8`]), one lane a code, and its scores are finished in
    /// one go.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn score_codes_avx2<'c, const SET: u8>(
        &self,
        count: usize,
        code: impl Fn(usize) -> &'c [u8; CODE_BYTES],
        out: &mut Vec<f32>,
    ) {
        use std::arch::x86_64::*;
        out.reserve(count);
        let lanes = self.lanes();
        let zero = _mm256_setzero_ps();
        let scale = _mm256_set1_ps(SCALE);
        let none = _mm256_set1_ps(f32::INFINITY);
        let whole = count - count % BLOCK;
        for at in (0..whole).step_by(BLOCK) {
            // per[i][s]: sum `s` (the four lines' numerators, then the
            // weights) of code `at + i`, by lanes. Built whole: an array
            // zeroed first and then written was a call of memset a block.
            let per: [[__m256; LINES + 1]; BLOCK] = std::array::from_fn(|i| {
                let c = code(at + i);
                self.sums_avx2::<SET>(&lanes, |o| code_lane(c, o), true)
            });
            let sums = |s: usize| sum_lanes8(&std::array::from_fn(|i| per[i][s]));
            let mut best = none;
            for t in 0..LINES {
                if takes_turn(SET, t) {
                    best = _mm256_min_ps(best, sums(t));
                }
            }
            let den = sums(LINES);
            let score = _mm256_div_ps(best, _mm256_mul_ps(den, scale));
            let score = _mm256_blendv_ps(none, score, _mm256_cmp_ps(den, zero, _CMP_GT_OQ));
            let mut got = [0.0f32; BLOCK];
            // SAFETY: `got` holds eight floats.
            unsafe { _mm256_storeu_ps(got.as_mut_ptr(), score) };
            out.extend_from_slice(&got);
        }
        for i in whole..count {
            let c = code(i);
            out.push(self.chord_avx2::<SET>(&lanes, |o| code_lane(c, o), true));
        }
    }

    /// [`ChordQuery::score_centre`] in AVX2, as [`ChordQuery::score_run_avx2`]
    /// with the centre's unit-scale floats in code units and every
    /// direction counted.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn score_centres_avx2(&self, centres: &[f32], out: &mut Vec<f32>) {
        use std::arch::x86_64::*;
        out.reserve(centres.len() / CENTRE);
        let lanes = self.lanes();
        let scale = _mm256_set1_ps(SCALE);
        for c in centres.chunks_exact(CENTRE) {
            let p = c.as_ptr();
            // SAFETY: every load reads 8 floats within one centre.
            let lane = |o: usize| unsafe { _mm256_mul_ps(scale, _mm256_loadu_ps(p.add(o))) };
            out.push(self.chord_avx2::<EVERY_TURN>(&lanes, lane, false));
        }
    }

    /// The query's coordinates at each line and its weights as 8-lane
    /// vectors.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn lanes(&self) -> QueryLanes {
        use std::arch::x86_64::*;
        // SAFETY: every load reads 8 floats within one of the query's
        // arrays of 16.
        let load =
            |a: &[f32; DIRECTIONS], h: usize| unsafe { _mm256_loadu_ps(a.as_ptr().add(8 * h)) };
        QueryLanes {
            q: std::array::from_fn(|t| {
                std::array::from_fn(|j| std::array::from_fn(|h| load(&self.q[t][j], h)))
            }),
            w: [load(&self.w, 0), load(&self.w, 1)],
        }
    }

    /// The lowest over the turns of the weighted mean chord to one pose
    /// whose coordinate `j` of directions `8h..8h + 8` is `lane(16 j + 8
    /// h)` in code units. With `masked`, directions that are zero on the
    /// pose's side are left out ([`ChordQuery::score`]); without, every
    /// direction counts ([`ChordQuery::score_centre`]). At the turns of
    /// `SET` ([`takes_turn`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn chord_avx2<const SET: u8>(
        &self,
        l: &QueryLanes,
        lane: impl Fn(usize) -> std::arch::x86_64::__m256,
        masked: bool,
    ) -> f32 {
        use std::arch::x86_64::_mm256_setzero_ps;
        let [n0, n1, n2, n3, den] = self.sums_avx2::<SET>(l, lane, masked);
        let nums = hsum4([n0, n1, n2, n3]);
        let den = hsum4([
            den,
            _mm256_setzero_ps(),
            _mm256_setzero_ps(),
            _mm256_setzero_ps(),
        ])[0];
        let best = nums
            .into_iter()
            .enumerate()
            .filter(|&(t, _)| takes_turn(SET, t))
            .fold(f32::INFINITY, |b, (_, n)| b.min(n));
        if den > 0.0 {
            best / (den * SCALE)
        } else {
            f32::INFINITY
        }
    }

    /// [`ChordQuery::chord_avx2`]'s sums by lanes, not yet added up: each
    /// turn's weighted chords, then the weights counted. Only the chords
    /// of the turns of `SET` (the others' sums stay zero).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn sums_avx2<const SET: u8>(
        &self,
        l: &QueryLanes,
        lane: impl Fn(usize) -> std::arch::x86_64::__m256,
        masked: bool,
    ) -> [std::arch::x86_64::__m256; LINES + 1] {
        use std::arch::x86_64::*;
        let zero = _mm256_setzero_ps();
        let mut num = [zero; LINES];
        let mut den = zero;
        for h in 0..2 {
            let x = lane(8 * h);
            let y = lane(DIRECTIONS + 8 * h);
            let z = lane(2 * DIRECTIONS + 8 * h);
            let wm = if masked {
                let r = _mm256_fmadd_ps(z, z, _mm256_fmadd_ps(y, y, _mm256_mul_ps(x, x)));
                _mm256_and_ps(l.w[h], _mm256_cmp_ps(r, zero, _CMP_GT_OQ))
            } else {
                l.w[h]
            };
            den = _mm256_add_ps(den, wm);
            for (t, (n, qt)) in num.iter_mut().zip(&l.q).enumerate() {
                if !takes_turn(SET, t) {
                    continue;
                }
                let dx = _mm256_sub_ps(qt[0][h], x);
                let dy = _mm256_sub_ps(qt[1][h], y);
                let dz = _mm256_sub_ps(qt[2][h], z);
                let d2 = _mm256_fmadd_ps(dz, dz, _mm256_fmadd_ps(dy, dy, _mm256_mul_ps(dx, dx)));
                *n = _mm256_fmadd_ps(wm, _mm256_sqrt_ps(d2), *n);
            }
        }
        [num[0], num[1], num[2], num[3], den]
    }

    /// The cells in the order of their centre's mean chord to the query.
    pub fn cell_order(&self, cells: &Cells) -> Vec<u32> {
        let mut order = CellOrder::new(self, cells);
        order.first(cells.len()).to_vec()
    }
}

/// The cells in the order of their centre's mean chord to a query
/// ([`ChordQuery::cell_order`]), put in order only as far as asked: a
/// query whose probe finds a close match wants 4 of the 3,167 cells of 10M
/// frames, and sorting them all took 0.19 ms.
pub struct CellOrder {
    /// Each cell's centre score ([`total_order_bits`]) above its number:
    /// the first `prefix.len()` in order, the rest after them unordered.
    keys: Vec<u64>,
    /// The cells of the ordered keys.
    prefix: Vec<u32>,
}

impl CellOrder {
    pub fn new(q: &ChordQuery, cells: &Cells) -> CellOrder {
        let mut scores = Vec::new();
        q.score_centres(&cells.centres[..cells.len() * CENTRE], &mut scores);
        CellOrder {
            keys: scores
                .into_iter()
                .zip(0u32..)
                .map(|(d, c)| (total_order_bits(d) as u64) << 32 | c as u64)
                .collect(),
            prefix: Vec::new(),
        }
    }

    /// The first `m` cells in order (every cell when there are fewer).
    pub fn first(&mut self, m: usize) -> &[u32] {
        let m = m.min(self.keys.len());
        let done = self.prefix.len();
        if m > done {
            let rest = &mut self.keys[done..];
            rest.select_nth_unstable(m - done - 1);
            rest[..m - done].sort_unstable();
            self.prefix
                .extend(self.keys[done..m].iter().map(|&k| k as u32));
        }
        &self.prefix[..m]
    }
}

/// Scans the cells nearest the query until at least `scan` items (and at
/// least `n`) have been scored; returns the `n` items of lowest mean
/// chord, best first, with their scores. At the query's own hip line: the
/// search turns it first ([`ChordQuery::toward_nearest`]); the tests' scan.
#[cfg(test)]
pub fn nearest_by_chords(
    q: &ChordQuery,
    cells: &Cells,
    codes: &[u8],
    radii: &[u8],
    scan: usize,
    n: usize,
) -> Vec<(f32, u32)> {
    nearest_in(
        q,
        cells,
        codes,
        radii,
        &mut CellOrder::new(q, cells),
        scan,
        n,
    )
    .into_sorted()
}

/// [`nearest_by_chords`] in `order`, putting only as many cells in order
/// as the scan takes, and the items only as far as asked ([`Ranked`]).
pub fn nearest_in(
    q: &ChordQuery,
    cells: &Cells,
    codes: &[u8],
    radii: &[u8],
    order: &mut CellOrder,
    scan: usize,
    n: usize,
) -> Ranked {
    let want = scan_wants(cells, scan, n);
    // Twice the cells of a mean size that would hold `want`, then twice as
    // many until they hold it.
    let mean = cells.item_count().div_ceil(cells.len().max(1)).max(1);
    let mut m = 2 * want.div_ceil(mean) + 8;
    loop {
        let first = order.first(m);
        let held: usize = first.iter().map(|&c| cells.items(c as usize).len()).sum();
        if held >= want || first.len() == cells.len() {
            return nearest_in_order(q, cells, codes, radii, first, scan, n);
        }
        m *= 2;
    }
}

/// Items a scan of `scan` items for the best `n` scores: at least both, at
/// most every item.
fn scan_wants(cells: &Cells, scan: usize, n: usize) -> usize {
    scan.max(n).min(cells.item_count())
}

/// [`nearest_by_chords`] with the cells' order ([`ChordQuery::cell_order`])
/// given, the items put in order only as far as asked ([`Ranked`]).
pub fn nearest_in_order(
    q: &ChordQuery,
    cells: &Cells,
    codes: &[u8],
    radii: &[u8],
    order: &[u32],
    scan: usize,
    n: usize,
) -> Ranked {
    let want = scan_wants(cells, scan, n);
    let mut taken = 0usize;
    let mut last = 0;
    for &c in order {
        if taken >= want {
            break;
        }
        taken += cells.items(c as usize).len();
        last += 1;
    }
    lowest_of_cells(q, cells, codes, radii, &order[..last], n)
}

/// Whether any item of the cells `among` is within `bar` of the query by
/// the mean chord. Scans them in order and stops at the first such item (a
/// query with a close match finds one early).
pub fn any_within(q: &ChordQuery, cells: &Cells, codes: &[u8], among: &[u32], bar: f32) -> bool {
    /// Codes scored between checks.
    const RUN: usize = 256;
    let mut s = Vec::with_capacity(RUN);
    for &c in among {
        let r = cells.items(c as usize);
        for run in codes[r.start * CODE_BYTES..r.end * CODE_BYTES].chunks(RUN * CODE_BYTES) {
            s.clear();
            q.score_run(run, &mut s);
            if s.iter().any(|&d| d <= bar) {
                return true;
            }
        }
    }
    false
}

/// The `n` items of the cells `taken` of lowest mean chord to the query
/// at every line ([`ChordQuery::score`]), ranked (ties by item), scored
/// in parallel and skipping what cannot be among them ([`bounded_scan`]):
/// the best `n` of a scan of every item of those cells.
///
/// Until 2026-12-25 (third session) a far scan of more than four times
/// `n` items ranked every item at two of its four lines first (the
/// middle turn and the own hip line, half the chords), and only the best
/// four times `n` of those at the other two turns too: a ranking that
/// could miss an item whose best line was a turn. Scoring every line at
/// once costs 1.6 times as much a code (`cargo bench --bench scan`), but
/// the bar is then the `n`-th score at every line rather than the
/// 4n-th at two, so the bound skips more, and neither the selection of
/// the 4n nor the gathered second pass is needed: far queries 17-28%
/// faster at 1M, 10M and on a dense store, with the same answers
/// (docs/benchmarks-extra.md).
fn lowest_of_cells(
    q: &ChordQuery,
    cells: &Cells,
    codes: &[u8],
    radii: &[u8],
    taken: &[u32],
    n: usize,
) -> Ranked {
    let pass = bounded_scan(q, cells, codes, radii, taken, n);
    Ranked {
        keys: keep_lowest(&pass.keys, n),
        done: 0,
    }
}

/// Codes the scan's workers take at a time ([`bounded_scan`]): a few
/// cells, between two updates of the bar.
const PASS_CHUNK: usize = 4096;

/// Buckets the far scan counts its scores in: [`PER_BUCKET`] a unit of
/// mean chord up to 2 (the longest chord), and one for the rest.
const BUCKETS: usize = 1025;
const PER_BUCKET: f32 = 512.0;

/// The bucket of a score ([`BUCKETS`]).
#[inline(always)]
fn bucket(d: f32) -> usize {
    if d < 2.0 {
        (d * PER_BUCKET) as usize
    } else {
        BUCKETS - 1
    }
}

/// The keys ([`order_key`]) at every line ([`ChordQuery::score`]) of
/// the items of the cells `taken` that can be among the `first` lowest,
/// in pieces: at least every item among those `first`, and only items
/// scored no higher than a bar that `first` scored items are within.
///
/// The workers take the cells in order, a few at a time, and count each
/// score within the bar in a bucket of a tally they share; the bar is the
/// top of the lowest buckets that hold `first` scores, and only falls. An
/// item above the bar cannot be among the lowest `first`, so its key is
/// not kept; and by the triangle inequality the start of a run, where the
/// items lie nearest their centre, can be skipped unscored once its items
/// must score above the bar at every line ([`LineBound`]). So the keys'
/// lowest `first` are those of a scan of every item.
fn bounded_scan(
    q: &ChordQuery,
    cells: &Cells,
    codes: &[u8],
    radii: &[u8],
    taken: &[u32],
    first: usize,
) -> BoundedScan {
    use std::sync::atomic::{AtomicU32, AtomicUsize, Ordering::Relaxed};
    // The cells in pieces of at least PASS_CHUNK items.
    let mut chunks = vec![0];
    let mut held = 0;
    for (i, &c) in taken.iter().enumerate() {
        held += cells.items(c as usize).len();
        if held >= PASS_CHUNK {
            chunks.push(i + 1);
            held = 0;
        }
    }
    if *chunks.last().expect("a start") < taken.len() {
        chunks.push(taken.len());
    }
    let tally: Vec<AtomicU32> = (0..BUCKETS).map(|_| AtomicU32::new(0)).collect();
    let bar = AtomicU32::new(u32::MAX);
    let next = AtomicUsize::new(0);
    let finite = total_order_bits(f32::INFINITY);
    let bound = LineBound::new(q);
    let (keys, scored): (Vec<Vec<u64>>, Vec<usize>) = (0..rayon::current_num_threads())
        .into_par_iter()
        .map(|_| {
            let (mut keys, mut s, mut scored) = (Vec::new(), Vec::new(), 0);
            let mut counts = vec![0u32; BUCKETS];
            loop {
                let i = next.fetch_add(1, Relaxed);
                if i + 1 >= chunks.len() {
                    break;
                }
                let below = bar.load(Relaxed);
                let skip_bar = (below < finite).then(|| from_total_order_bits(below));
                for &c in &taken[chunks[i]..chunks[i + 1]] {
                    let c = c as usize;
                    let chords = skip_bar.map(|_| bound.chords(cells.centre(c)));
                    for run in cells.runs(c) {
                        let items = cells.run_items(run);
                        let mut from = items.start;
                        if let (Some(b), Some(a)) = (skip_bar, &chords) {
                            let t = bound.skip_below(a, cells.patterns[run], b);
                            if t > 0.0 {
                                from += radii[items.clone()]
                                    .partition_point(|&r| r != FAR_RADIUS && (r as f32) < t);
                            }
                        }
                        s.clear();
                        q.score_run(&codes[from * CODE_BYTES..items.end * CODE_BYTES], &mut s);
                        scored += s.len();
                        for (&d, it) in s.iter().zip(from as u32..) {
                            if total_order_bits(d) <= below {
                                counts[bucket(d)] += 1;
                                keys.push(order_key(d, it));
                            }
                        }
                    }
                }
                // The counts shared, and the bar lowered to the top of the
                // lowest buckets holding `first` scores. Only scores within
                // the bar are counted (at 1M frames, counting every score
                // cost what skipping saved): the bar only falls, so the
                // buckets above it never count again, and those up to it
                // hold every score.
                let within = skip_bar.map_or(BUCKETS, |b| (bucket(b) + 1).min(BUCKETS));
                for (t, c) in tally[..within].iter().zip(&mut counts[..within]) {
                    if *c > 0 {
                        t.fetch_add(*c, Relaxed);
                        *c = 0;
                    }
                }
                let mut sum = 0usize;
                for (b, t) in tally[..within.min(BUCKETS - 1)].iter().enumerate() {
                    sum += t.load(Relaxed) as usize;
                    if sum >= first {
                        let top = (b + 1) as f32 / PER_BUCKET;
                        bar.fetch_min(total_order_bits(top), Relaxed);
                        break;
                    }
                }
            }
            (keys, scored)
        })
        .unzip();
    BoundedScan {
        keys,
        scored: scored.iter().sum(),
    }
}

/// What [`bounded_scan`] kept: the keys, in pieces, and how many items
/// it scored (the others it skipped).
struct BoundedScan {
    keys: Vec<Vec<u64>>,
    /// Read by the tests, which check that the bound skips.
    #[cfg_attr(not(test), allow(dead_code))]
    scored: usize,
}

/// Slack on the scan's bar for the rounding of a score's sums against
/// its bound's ([`LineBound::skip_below`]): a mean chord of 1e-4,
/// where the sums differ by about 1e-6.
const BAR_SLACK: f32 = 1e-4;

/// A query as the far scan bounds codes by: per direction, the chord
/// from the query (at one line) to a code is at least the
/// chord from the query to the code's centre less the chord from the
/// centre to the code. Summed with the query's weights over the
/// directions a code shares with it, the code's mean chord is at least
/// its centre's over those directions less the code's own weighted chords
/// to the centre, and those are at most its radius ([`radius`], by the
/// base weights over its own directions) times the base weights' sum over
/// them times the largest ratio of the query's weight to the base weight.
struct LineBound<'a> {
    q: &'a ChordQuery,
    base: [f32; DIRECTIONS],
    /// The query's weight over the base weight (infinite where only the
    /// query weighs a direction).
    ratio: [f32; DIRECTIONS],
}

impl LineBound<'_> {
    fn new(q: &ChordQuery) -> LineBound<'_> {
        let base = crate::descriptor::base_weights();
        let ratio = std::array::from_fn(|k| {
            if q.w[k] == 0.0 {
                0.0
            } else if base[k] > 0.0 {
                q.w[k] / base[k]
            } else {
                f32::INFINITY
            }
        });
        LineBound { q, base, ratio }
    }

    /// The chords from the query at each of its lines to a centre, per
    /// direction, in code units.
    fn chords(&self, centre: &[f32]) -> [[f32; DIRECTIONS]; LINES] {
        std::array::from_fn(|line| {
            let q = &self.q.q[line];
            std::array::from_fn(|k| {
                let d = [0, 1, 2].map(|j| q[j][k] - centre[j * DIRECTIONS + k] * SCALE);
                (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
            })
        })
    }

    /// The radius bytes below which the items of a run of `pattern`, with
    /// `chords` from the query to their centre, score above `bar` at every
    /// line (as a float; 0 when none can be told).
    fn skip_below(&self, chords: &[[f32; DIRECTIONS]; LINES], pattern: u32, bar: f32) -> f32 {
        chords
            .iter()
            .map(|c| self.skip_below_at(c, pattern, bar))
            .fold(f32::INFINITY, f32::min)
    }

    /// [`LineBound::skip_below`] at one line, of `chords` to the centre.
    fn skip_below_at(&self, chords: &[f32; DIRECTIONS], pattern: u32, bar: f32) -> f32 {
        if pattern & MIXED != 0 {
            return 0.0;
        }
        let (mut num, mut den, mut base, mut ratio) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
        for k in (0..DIRECTIONS).filter(|&k| pattern >> k & 1 == 1) {
            num += self.q.w[k] * chords[k];
            den += self.q.w[k];
            base += self.base[k];
            ratio = ratio.max(self.ratio[k]);
        }
        if den <= 0.0 || !ratio.is_finite() {
            return 0.0;
        }
        let over = num - den * SCALE * (bar + BAR_SLACK);
        if over > 0.0 {
            RADIUS_STEPS * over / (ratio * base)
        } else {
            0.0
        }
    }
}

/// The `m` lowest of the keys of `pieces` (all distinct), in no order.
/// The bar is first taken from every 16th key, a little past the `m`-th's
/// expected place, so that the full selection runs on about `m` keys
/// rather than all; when fewer than `m` keys are within it, on all.
fn keep_lowest(pieces: &[Vec<u64>], m: usize) -> Vec<u64> {
    const STEP: usize = 16;
    let all = || pieces.iter().flatten().copied();
    if m == 0 {
        return Vec::new();
    }
    let mut sample: Vec<u64> = all().step_by(STEP).collect();
    let rank = (m + m / 4).div_ceil(STEP);
    let mut keys: Vec<u64> = if rank < sample.len() {
        let bar = *sample.select_nth_unstable(rank).1;
        let within: Vec<Vec<u64>> = pieces
            .par_iter()
            .map(|p| p.iter().copied().filter(|&k| k <= bar).collect())
            .collect();
        within.concat()
    } else {
        Vec::new()
    };
    if keys.len() < m {
        keys = all().collect();
    }
    if keys.len() > m {
        keys.select_nth_unstable(m - 1);
        keys.truncate(m);
    }
    keys
}

/// `d`'s bits as an integer ordered as `f32::total_cmp` orders floats.
#[inline(always)]
fn total_order_bits(d: f32) -> u32 {
    let b = d.to_bits();
    if b >> 31 == 1 { !b } else { b | 1 << 31 }
}

/// An item scored `d` as one integer: the score's [`total_order_bits`]
/// above the item, so that keys compare as [`best`] orders.
#[inline(always)]
fn order_key(d: f32, it: u32) -> u64 {
    (total_order_bits(d) as u64) << 32 | it as u64
}

/// The item and score of an [`order_key`].
#[inline(always)]
fn from_order_key(k: u64) -> (f32, u32) {
    (from_total_order_bits((k >> 32) as u32), k as u32)
}

/// The inverse of [`total_order_bits`].
#[inline(always)]
fn from_total_order_bits(k: u32) -> f32 {
    f32::from_bits(if k >> 31 == 1 { k & !(1 << 31) } else { !k })
}

/// Scored items, put in order by (score, item) only as far as asked: a
/// far query's rounds take the first 100, 200, 400 and so on of the 6,400
/// its cell scan ranks, and most stop within the first thousand (sorting
/// all 6,400 took 0.14-0.19 ms of its 2.3 at 1M frames).
pub struct Ranked {
    /// [`order_key`]s: the first `done` in order, the rest after them.
    keys: Vec<u64>,
    done: usize,
}

impl Ranked {
    pub fn len(&self) -> usize {
        self.keys.len()
    }

    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }

    /// The items from place `from` to place `to` (at most the count) in
    /// order, with their scores, best first. Puts at least an eighth of
    /// the items in order at a time (each time costs a selection over the
    /// rest).
    pub fn range(&mut self, from: usize, to: usize) -> Vec<(f32, u32)> {
        let to = to.min(self.keys.len());
        if to > self.done {
            let upto = to.max(self.done + self.keys.len() / 8).min(self.keys.len());
            let rest = &mut self.keys[self.done..];
            rest.select_nth_unstable(upto - self.done - 1);
            rest[..upto - self.done].sort_unstable();
            self.done = upto;
        }
        self.keys[from.min(to)..to]
            .iter()
            .map(|&k| from_order_key(k))
            .collect()
    }

    /// Every item in order, with its score, best first.
    pub fn into_sorted(mut self) -> Vec<(f32, u32)> {
        self.range(0, self.keys.len())
    }
}

/// The `n` lowest of `v`, ascending (ties by item).
pub fn best(mut v: Vec<(f32, u32)>, n: usize) -> Vec<(f32, u32)> {
    let m = n.min(v.len());
    if m == 0 {
        return Vec::new();
    }
    let cmp = |a: &(f32, u32), b: &(f32, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
    v.select_nth_unstable_by(m - 1, cmp);
    v.truncate(m);
    // Elements the order ties are identical: unstable sorts as stable.
    v.sort_unstable_by(cmp);
    v
}

/// Cells for `n` items: about the square root of `n` (so that a cell
/// holds about as many items as there are cells) up to [`CELL_ITEMS`]
/// squared items, and one per [`CELL_ITEMS`] items beyond, between 1 and
/// [`MAX_CELLS`].
///
/// A far query scans a fixed count of mean cells
/// (`query::FAR_SCAN_CELLS`), so with square-root cells its scan grew with
/// the square root of the store: 150,000 codes at 1M frames, 475,000 at
/// 10M, where it was most of a far query's time. Cells of a fixed size
/// beyond 1M keep the scan at the 150 cells of about 1,000 items it was
/// measured with at 1M. On the evaluation's 10M store (100 queries of
/// skeletons not in the store, the evaluation's seed, `speed_halves` on a
/// copy with its index rebuilt, three runs each way) the far median fell
/// from 3.88-4.16 to 3.08-3.55 ms with recall@10 1.000 either way, where
/// 47 of the square-root cells (as many codes) lost answers (0.986): the
/// finer cells put the scan's codes nearer the query. In the whole 1M/10M
/// evaluation the far half's recall@10 at 10M fell from 1.000 to 0.995 at
/// the default budget (1.000 from a budget of 200) and the indexed median
/// grew 1.50x from 1M to 10M, not 2.21x (docs/benchmarks-extra.md, "Cells
/// of about 1,000 frames beyond 1M"). The other cost is at the build: the
/// assignment scores about 4 sqrt(C) centres a frame, 5.6 to 9.8 s at 10M
/// (`examples/index_phases.rs`).
pub fn cell_count(n: usize) -> usize {
    let root = (n as f64).sqrt().round() as usize;
    root.max(n / CELL_ITEMS).clamp(1, MAX_CELLS)
}

/// Items a cell holds on average in a store of more than this many
/// squared ([`cell_count`]).
pub const CELL_ITEMS: usize = 1000;

/// Most cells an index has: cells grow again past 16M frames. A far
/// query ranks every centre, at four turns, in floats: at 10M frames with
/// 10,027 cells that took 7.4% of its samples against the scan's 13.4%
/// (`perf record` of `examples/profile_query.rs`, 300 queries of
/// skeletons not in the store), so at this many cells the ranking costs
/// about what the scan of 150 cells does, and more cells would cost more
/// than they save.
pub const MAX_CELLS: usize = 16384;
/// Sample codes per cell the centres are fitted on.
const SAMPLE_PER_CELL: usize = 24;
/// Lloyd iterations of the fit.
const FIT_ROUNDS: usize = 8;
/// Coarse groups of centres searched per item at assignment.
const PROBE_GROUPS: usize = 3;

fn unit(c: &[u8]) -> [f32; CENTRE] {
    std::array::from_fn(|i| c[i] as i8 as f32 / SCALE)
}

/// Lanes of [`weighted_d2`]'s partial sums.
#[cfg(test)]
const LANES: usize = 8;

/// The weighted squared distance of two centres' coordinates, plainly: the
/// oracle of [`Blocks`].
#[cfg(test)]
fn weighted_d2(a: &[f32], b: &[f32], w: &[f32; DIRECTIONS]) -> f32 {
    let a: &[f32; CENTRE] = a.try_into().expect("a centre");
    let b: &[f32; CENTRE] = b.try_into().expect("a centre");
    let mut acc = [0.0f32; LANES];
    for h in 0..DIRECTIONS / LANES {
        for (l, s) in acc.iter_mut().enumerate() {
            let k = h * LANES + l;
            let dx = a[k] - b[k];
            let dy = a[DIRECTIONS + k] - b[DIRECTIONS + k];
            let dz = a[2 * DIRECTIONS + k] - b[2 * DIRECTIONS + k];
            *s += w[k] * (dx * dx + dy * dy + dz * dz);
        }
    }
    acc.iter().sum()
}

/// The nearest of `among` by [`weighted_d2`] (the tests' oracle).
#[cfg(test)]
fn nearest_of(x: &[f32], centres: &[f32], among: &[u32], w: &[f32; DIRECTIONS]) -> u32 {
    let mut best = (f32::INFINITY, 0u32);
    for &c in among {
        let d = weighted_d2(x, &centres[c as usize * CENTRE..][..CENTRE], w);
        if d < best.0 {
            best = (d, c);
        }
    }
    best.1
}

/// k-means (Lloyd, weighted squared distance, which the mean minimises) of
/// `points` into `k` centres, seeded with evenly spaced points. Above
/// [`PLAIN_CENTRES`] centres each round assigns by [`assign`]'s two-level
/// search.
fn kmeans(points: &[[f32; CENTRE]], k: usize, w: &[f32; DIRECTIONS]) -> Vec<f32> {
    let k = k.clamp(1, points.len().max(1));
    let mut centres: Vec<f32> = (0..k)
        .flat_map(|j| {
            points
                .get(j * points.len() / k)
                .copied()
                .unwrap_or([0.0; CENTRE])
        })
        .collect();
    for _ in 0..FIT_ROUNDS {
        let of = assign(points.len(), |i| points[i], &centres, w);
        let mut sum = vec![0.0f64; k * CENTRE];
        let mut count = vec![0usize; k];
        for (p, &c) in points.iter().zip(&of) {
            count[c as usize] += 1;
            for (s, x) in sum[c as usize * CENTRE..][..CENTRE].iter_mut().zip(p) {
                *s += *x as f64;
            }
        }
        for c in 0..k {
            // An empty cell keeps its centre.
            if count[c] > 0 {
                for i in 0..CENTRE {
                    centres[c * CENTRE + i] = (sum[c * CENTRE + i] / count[c] as f64) as f32;
                }
            }
        }
    }
    centres
}

/// Up to this many centres, [`assign`] compares every point with every
/// centre.
const PLAIN_CENTRES: usize = 64;

/// Centres made ready for ranking by the weighted squared distance, eight
/// at a time: `|x - c|^2_w = |x|^2_w - 2 x.(w c) + |c|^2_w`, and `|x|^2_w`
/// is the same for every centre, so `|c|^2_w - 2 x.(w c)` ranks them as
/// [`weighted_d2`] does (up to rounding), with one multiply-add a
/// coordinate. The centres of a list are stored in blocks of
/// [`BLOCK_LANES`], coordinate by coordinate (a block's first coordinate
/// for its eight centres, then its second...), so that one point's
/// coordinate, broadcast, meets eight centres in one multiply-add and no
/// horizontal sums are needed. The AVX2 form and the portable one compute
/// every lane in the same order of fused multiply-adds: the same scores,
/// bit for bit.
struct Blocks {
    /// Per block, [`CENTRE`] rows of [`BLOCK_LANES`]: `-2 w c` of each
    /// lane's centre (0 for a padding lane).
    m: Vec<f32>,
    /// Per block, each lane's `|c|^2_w` (infinite for a padding lane, so
    /// that it is never the nearest).
    norm: Vec<f32>,
    /// Per block, each lane's centre (`u32::MAX` for a padding lane).
    id: Vec<u32>,
    /// Whether the AVX2 form may be used.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    avx2: bool,
}

/// Centres a block of [`Blocks`] holds.
const BLOCK_LANES: usize = 8;
/// Blocks the AVX2 form scores per pass over a point's coordinates.
#[cfg(target_arch = "x86_64")]
const PASS_BLOCKS: usize = 4;

impl Blocks {
    /// The centres of each list of `lists` (indices into `centres`), each
    /// list starting a new block; returns the blocks and each list's
    /// range of blocks.
    fn new(
        centres: &[f32],
        lists: &[Vec<u32>],
        w: &[f32; DIRECTIONS],
    ) -> (Blocks, Vec<std::ops::Range<usize>>) {
        let total: usize = lists.iter().map(|l| l.len().div_ceil(BLOCK_LANES)).sum();
        let mut b = Blocks {
            m: vec![0.0; total * CENTRE * BLOCK_LANES],
            norm: vec![f32::INFINITY; total * BLOCK_LANES],
            id: vec![u32::MAX; total * BLOCK_LANES],
            avx2: avx2_fma(),
        };
        let mut ranges = Vec::with_capacity(lists.len());
        let mut at = 0;
        for list in lists {
            let first = at;
            for chunk in list.chunks(BLOCK_LANES) {
                for (l, &c) in chunk.iter().enumerate() {
                    let x = &centres[c as usize * CENTRE..][..CENTRE];
                    let mut norm = 0.0f32;
                    for (i, &v) in x.iter().enumerate() {
                        let wv = w[i % DIRECTIONS] * v;
                        b.m[(at * CENTRE + i) * BLOCK_LANES + l] = -2.0 * wv;
                        norm += wv * v;
                    }
                    b.norm[at * BLOCK_LANES + l] = norm;
                    b.id[at * BLOCK_LANES + l] = c;
                }
                at += 1;
            }
            ranges.push(first..at);
        }
        (b, ranges)
    }

    /// The scores of every lane of `blocks`, into `out` (cleared first;
    /// [`BLOCK_LANES`] a block, padding lanes infinite).
    fn scores(&self, x: &[f32; CENTRE], blocks: std::ops::Range<usize>, out: &mut Vec<f32>) {
        out.clear();
        out.resize(blocks.len() * BLOCK_LANES, 0.0);
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only where the CPU has AVX2 and FMA.
            unsafe { self.scores_avx2(x, blocks, out) };
            return;
        }
        self.scores_portable(x, blocks, out);
    }

    /// [`Blocks::scores`], one lane at a time.
    fn scores_portable(&self, x: &[f32; CENTRE], blocks: std::ops::Range<usize>, out: &mut [f32]) {
        for (k, b) in blocks.enumerate() {
            let m = &self.m[b * CENTRE * BLOCK_LANES..][..CENTRE * BLOCK_LANES];
            for l in 0..BLOCK_LANES {
                let mut s = self.norm[b * BLOCK_LANES + l];
                for (i, &xi) in x.iter().enumerate() {
                    s = xi.mul_add(m[i * BLOCK_LANES + l], s);
                }
                out[k * BLOCK_LANES + l] = s;
            }
        }
    }

    /// [`Blocks::scores`] in AVX2: [`PASS_BLOCKS`] blocks per pass over the
    /// point's coordinates, each coordinate broadcast once a pass.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn scores_avx2(
        &self,
        x: &[f32; CENTRE],
        blocks: std::ops::Range<usize>,
        out: &mut [f32],
    ) {
        use std::arch::x86_64::*;
        const ROW: usize = CENTRE * BLOCK_LANES;
        assert!(blocks.end * BLOCK_LANES <= self.norm.len());
        assert_eq!(self.m.len(), self.norm.len() * CENTRE);
        assert_eq!(out.len(), blocks.len() * BLOCK_LANES);
        let first = blocks.start;
        let mut b = blocks.start;
        // SAFETY (every intrinsic below): the features are enabled for this
        // function; block `b < blocks.end` has ROW floats of `m` from
        // `b * ROW` and BLOCK_LANES of `norm` from `b * BLOCK_LANES` (as
        // asserted, `m` holding ROW per block of `norm`), and each store
        // writes the BLOCK_LANES floats of `out` for block `b`.
        unsafe {
            while b + PASS_BLOCKS <= blocks.end {
                let mut acc: [__m256; PASS_BLOCKS] = std::array::from_fn(|j| {
                    _mm256_loadu_ps(self.norm.as_ptr().add((b + j) * BLOCK_LANES))
                });
                let m = self.m.as_ptr().add(b * ROW);
                for (i, &xi) in x.iter().enumerate() {
                    let xb = _mm256_set1_ps(xi);
                    for (j, a) in acc.iter_mut().enumerate() {
                        *a = _mm256_fmadd_ps(
                            xb,
                            _mm256_loadu_ps(m.add(j * ROW + i * BLOCK_LANES)),
                            *a,
                        );
                    }
                }
                for (j, a) in acc.iter().enumerate() {
                    _mm256_storeu_ps(out.as_mut_ptr().add((b + j - first) * BLOCK_LANES), *a);
                }
                b += PASS_BLOCKS;
            }
            while b < blocks.end {
                let mut a = _mm256_loadu_ps(self.norm.as_ptr().add(b * BLOCK_LANES));
                let m = self.m.as_ptr().add(b * ROW);
                for (i, &xi) in x.iter().enumerate() {
                    a = _mm256_fmadd_ps(
                        _mm256_set1_ps(xi),
                        _mm256_loadu_ps(m.add(i * BLOCK_LANES)),
                        a,
                    );
                }
                _mm256_storeu_ps(out.as_mut_ptr().add((b - first) * BLOCK_LANES), a);
                b += 1;
            }
        }
    }

    /// Offers every centre of `blocks` to `best` (score, centre), in block
    /// and lane order, replacing it only by a lower score (so the first of
    /// equals stays); `buf` is scratch.
    #[inline(always)]
    fn nearest(
        &self,
        x: &[f32; CENTRE],
        blocks: std::ops::Range<usize>,
        buf: &mut Vec<f32>,
        best: &mut (f32, u32),
    ) {
        let ids = &self.id[blocks.start * BLOCK_LANES..blocks.end * BLOCK_LANES];
        self.scores(x, blocks, buf);
        for (&d, &c) in buf.iter().zip(ids) {
            if d < best.0 {
                *best = (d, c);
            }
        }
    }
}

/// Dimensions of [`Bounds`]' projection.
const BOUND_DIMS: usize = 8;

/// Lower bounds of [`Blocks`]' scores, eight centres at a time, from a
/// projection onto the [`BOUND_DIMS`] principal axes of the weighted
/// centres: a projection onto orthonormal axes shortens every distance,
/// so `|P x - P c|^2 - |x|^2_w` is at most `|x - c|^2_w - |x|^2_w`, the
/// score. A block whose lowest bound is above the best score so far
/// cannot hold a lower one, and [`TwoLevel`] skips it: the same centre
/// wins as without the bounds, at a fraction of the multiply-adds.
struct Bounds {
    /// [`BOUND_DIMS`] axes of [`CENTRE`] coordinates, each coordinate
    /// times the square root of its direction's weight.
    axes: Vec<f32>,
    /// Per block, [`BOUND_DIMS`] rows of [`BLOCK_LANES`]: `-2 P c` of
    /// each lane's centre (0 for a padding lane).
    m: Vec<f32>,
    /// Per block, each lane's `|P c|^2` (infinite for a padding lane).
    norm: Vec<f32>,
}

impl Bounds {
    /// The bounds of `blocks` (built from `centres` by [`Blocks::new`]
    /// with the same `lists`).
    fn new(centres: &[f32], lists: &[Vec<u32>], w: &[f32; DIRECTIONS]) -> Bounds {
        let k = centres.len() / CENTRE;
        let root: [f32; CENTRE] = std::array::from_fn(|i| w[i % DIRECTIONS].sqrt());
        // Principal axes of the weighted centres, as the key's are fitted.
        let weighted: Vec<[f32; CENTRE]> = (0..k)
            .map(|c| std::array::from_fn(|i| root[i] * centres[c * CENTRE + i]))
            .collect();
        let fitted = super::Projection::fit_rows(&weighted, BOUND_DIMS);
        let axes: Vec<f32> = fitted
            .basis
            .chunks_exact(CENTRE)
            .flat_map(|axis| axis.iter().zip(&root).map(|(v, r)| v * r))
            .collect();
        let total: usize = lists.iter().map(|l| l.len().div_ceil(BLOCK_LANES)).sum();
        let mut b = Bounds {
            axes,
            m: vec![0.0; total * BOUND_DIMS * BLOCK_LANES],
            norm: vec![f32::INFINITY; total * BLOCK_LANES],
        };
        let mut at = 0;
        for list in lists {
            for chunk in list.chunks(BLOCK_LANES) {
                for (l, &c) in chunk.iter().enumerate() {
                    let p = b.project(
                        centres[c as usize * CENTRE..][..CENTRE]
                            .try_into()
                            .expect("a centre"),
                    );
                    for (d, &v) in p.iter().enumerate() {
                        b.m[(at * BOUND_DIMS + d) * BLOCK_LANES + l] = -2.0 * v;
                    }
                    b.norm[at * BLOCK_LANES + l] = p.iter().map(|v| v * v).sum();
                }
                at += 1;
            }
        }
        b
    }

    /// `P x`.
    fn project(&self, x: &[f32; CENTRE]) -> [f32; BOUND_DIMS] {
        std::array::from_fn(|d| {
            let axis: &[f32; CENTRE] = self.axes[d * CENTRE..][..CENTRE]
                .try_into()
                .expect("an axis");
            super::dot(axis, x)
        })
    }

    /// The lowest bound among block `b`'s lanes, for a point whose
    /// projection is `p` and for which `base` is `|P x|^2 - |x|^2_w`.
    #[inline(always)]
    fn lowest(&self, p: &[f32; BOUND_DIMS], base: f32, b: usize) -> f32 {
        let m = &self.m[b * BOUND_DIMS * BLOCK_LANES..][..BOUND_DIMS * BLOCK_LANES];
        let mut acc: [f32; BLOCK_LANES] = self.norm[b * BLOCK_LANES..][..BLOCK_LANES]
            .try_into()
            .expect("a block");
        for (d, &pd) in p.iter().enumerate() {
            for (l, a) in acc.iter_mut().enumerate() {
                *a += pd * m[d * BLOCK_LANES + l];
            }
        }
        acc.iter().fold(f32::INFINITY, |lo, &a| lo.min(a)) + base
    }
}

/// [`Blocks::nearest`] over `blocks`, each block skipped when every lane's
/// bound (`point`: the point's projection, `|P x|^2 - |x|^2_w` and the
/// slack) is above the best score so far plus the slack: as
/// [`TwoLevel::nearest`]'s portable loop, in AVX2, with the bounds and
/// the scores a block in registers. The scores are [`Blocks::scores`]'
/// lane for lane (the same multiply-adds in the same order).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn bounded_nearest_avx2(
    centres: &Blocks,
    bounds: &Bounds,
    x: &[f32; CENTRE],
    point: (&[f32; BOUND_DIMS], f32, f32),
    blocks: std::ops::Range<usize>,
    best: &mut (f32, u32),
) {
    use std::arch::x86_64::*;
    const ROW: usize = CENTRE * BLOCK_LANES;
    const BOUND_ROW: usize = BOUND_DIMS * BLOCK_LANES;
    let (p, base, slack) = point;
    assert!(blocks.end * BLOCK_LANES <= centres.norm.len());
    assert!(blocks.end * BLOCK_LANES <= bounds.norm.len());
    assert_eq!(centres.m.len(), centres.norm.len() * CENTRE);
    assert_eq!(bounds.m.len(), bounds.norm.len() * BOUND_DIMS);
    // SAFETY (every intrinsic below): the features are enabled for this
    // function; block `b < blocks.end` has ROW floats of `centres.m` and
    // BOUND_ROW of `bounds.m` from `b` times those, and BLOCK_LANES of
    // each `norm` and of `centres.id` from `b * BLOCK_LANES` (asserted).
    unsafe {
        let ps: [__m256; BOUND_DIMS] = std::array::from_fn(|d| _mm256_set1_ps(p[d]));
        for b in blocks {
            let bm = bounds.m.as_ptr().add(b * BOUND_ROW);
            let mut lo = _mm256_loadu_ps(bounds.norm.as_ptr().add(b * BLOCK_LANES));
            for (d, pd) in ps.iter().enumerate() {
                lo = _mm256_fmadd_ps(*pd, _mm256_loadu_ps(bm.add(d * BLOCK_LANES)), lo);
            }
            // Lanes whose bound is not above the best so far (NaN-free:
            // codes and centres are finite).
            let bar = _mm256_set1_ps(best.0 + slack - base);
            if _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(lo, bar)) == 0 {
                continue;
            }
            let m = centres.m.as_ptr().add(b * ROW);
            let mut a = _mm256_loadu_ps(centres.norm.as_ptr().add(b * BLOCK_LANES));
            for (i, &xi) in x.iter().enumerate() {
                a = _mm256_fmadd_ps(
                    _mm256_set1_ps(xi),
                    _mm256_loadu_ps(m.add(i * BLOCK_LANES)),
                    a,
                );
            }
            let mut lanes = [0.0f32; BLOCK_LANES];
            _mm256_storeu_ps(lanes.as_mut_ptr(), a);
            let ids = &centres.id[b * BLOCK_LANES..][..BLOCK_LANES];
            for (&d, &c) in lanes.iter().zip(ids) {
                if d < best.0 {
                    *best = (d, c);
                }
            }
        }
    }
}

/// How far below the best score a bound must be for [`TwoLevel`] to skip
/// nothing, relative to `1 + |x|^2_w`: the bounds and scores are sums of
/// 8 and 48 products of numbers below 1 in `f32`, so each is within about
/// 1e-5 of its exact value; 1e-3 leaves room.
const BOUND_SLACK: f32 = 1e-3;

/// The sums of four vectors' 8 lanes each, in one reduction.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn hsum4(v: [std::arch::x86_64::__m256; 4]) -> [f32; 4] {
    use std::arch::x86_64::*;
    // Adjacent lanes summed within each vector, then adjacent pairs of
    // those: lane j of each 128-bit half of `c` holds the sum of that
    // half's four lanes of vector j.
    let a = _mm256_hadd_ps(v[0], v[1]);
    let b = _mm256_hadd_ps(v[2], v[3]);
    let c = _mm256_hadd_ps(a, b);
    let s = _mm_add_ps(_mm256_castps256_ps128(c), _mm256_extractf128_ps(c, 1));
    let mut out = [0.0f32; 4];
    // SAFETY: `out` holds four floats.
    unsafe { _mm_storeu_ps(out.as_mut_ptr(), s) };
    out
}

/// Code `i` of consecutive codes.
#[inline(always)]
fn code_at(codes: &[u8], i: usize) -> &[u8; CODE_BYTES] {
    codes[i * CODE_BYTES..][..CODE_BYTES]
        .try_into()
        .expect("a code")
}

/// Codes scored together by the AVX2 scan.
#[cfg(target_arch = "x86_64")]
const BLOCK: usize = 8;

/// Eight coordinates of a code from byte `o` on, as floats.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn code_lane(c: &[u8; CODE_BYTES], o: usize) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    let eight: &[u8; 8] = c[o..o + 8].try_into().expect("8 bytes of a code");
    // SAFETY: the load reads the 8 bytes of `eight`.
    unsafe { _mm256_cvtepi32_ps(_mm256_cvtepi8_epi32(_mm_loadl_epi64(eight.as_ptr().cast()))) }
}

/// The lane sums of eight vectors, lane `i` the sum of `v[i]`'s lanes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn sum_lanes8(v: &[std::arch::x86_64::__m256; BLOCK]) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    // Within each 128-bit half: pairs, then fours; the two halves of four
    // vectors' sums each end up in one half of `u`.
    let t = [0, 2, 4, 6].map(|i| _mm256_hadd_ps(v[i], v[i + 1]));
    let u0 = _mm256_hadd_ps(t[0], t[1]);
    let u1 = _mm256_hadd_ps(t[2], t[3]);
    _mm256_add_ps(
        _mm256_permute2f128_ps(u0, u1, 0x20),
        _mm256_permute2f128_ps(u0, u1, 0x31),
    )
}

/// Whether the CPU has AVX2 and FMA.
fn avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Each of `n` points' nearest centre: exhaustively up to
/// [`PLAIN_CENTRES`] centres, else the nearest among those of the
/// [`PROBE_GROUPS`] nearest of about sqrt(k) coarse groups of the centres
/// (so about 4 sqrt(k) comparisons a point instead of k). Distances are
/// ranked in [`Blocks`]' form.
fn assign(
    n: usize,
    point: impl Fn(usize) -> [f32; CENTRE] + Sync,
    centres: &[f32],
    w: &[f32; DIRECTIONS],
) -> Vec<u32> {
    assign_with(n, point, centres, w, true, true)
}

/// [`assign`], skipping blocks of centres by their [`Bounds`] when
/// `bounded`, and in AVX2 where the CPU has it when `avx2` (the same
/// answers every way: the tests' oracles are `false`).
fn assign_with(
    n: usize,
    point: impl Fn(usize) -> [f32; CENTRE] + Sync,
    centres: &[f32],
    w: &[f32; DIRECTIONS],
    bounded: bool,
    avx2: bool,
) -> Vec<u32> {
    let k = centres.len() / CENTRE;
    if k <= PLAIN_CENTRES {
        let (mut all, ranges) = Blocks::new(centres, &[(0..k as u32).collect()], w);
        all.avx2 &= avx2;
        let blocks = ranges[0].clone();
        return (0..n)
            .into_par_iter()
            .with_min_len(1024)
            .map_init(Vec::new, |buf: &mut Vec<f32>, i| {
                let mut best = (f32::INFINITY, 0u32);
                all.nearest(&point(i), blocks.clone(), buf, &mut best);
                best.1
            })
            .collect();
    }
    let centre_points: Vec<[f32; CENTRE]> = (0..k)
        .map(|c| {
            centres[c * CENTRE..][..CENTRE]
                .try_into()
                .expect("a centre")
        })
        .collect();
    let groups = kmeans(&centre_points, (k as f64).sqrt().ceil() as usize, w);
    let g = groups.len() / CENTRE;
    let (mut grouped, all_groups) = Blocks::new(&groups, &[(0..g as u32).collect()], w);
    grouped.avx2 &= avx2;
    let all_groups = all_groups[0].clone();
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); g];
    let mut buf = Vec::new();
    for (c, p) in centre_points.iter().enumerate() {
        let mut best = (f32::INFINITY, 0u32);
        grouped.nearest(p, all_groups.clone(), &mut buf, &mut best);
        members[best.1 as usize].push(c as u32);
    }
    let bounds = Bounds::new(centres, &members, w);
    let (mut centres, members) = Blocks::new(centres, &members, w);
    centres.avx2 &= avx2;
    let two_level = TwoLevel {
        groups: &grouped,
        all_groups,
        centres: &centres,
        members: &members,
        bounds: bounded.then_some(&bounds),
        w,
    };
    (0..n)
        .into_par_iter()
        .with_min_len(1024)
        .map_init(Vec::new, |buf: &mut Vec<f32>, i| {
            two_level.nearest(&point(i), buf)
        })
        .collect()
}

/// Centres grouped for [`assign`]'s two-level search.
struct TwoLevel<'a> {
    /// The groups' centres, in one list.
    groups: &'a Blocks,
    /// The blocks of `groups`.
    all_groups: std::ops::Range<usize>,
    /// The centres, group by group.
    centres: &'a Blocks,
    /// Each group's blocks of `centres`.
    members: &'a [std::ops::Range<usize>],
    /// Lower bounds of `centres`' scores, to skip blocks by (`None`: score
    /// every block, the tests' oracle).
    bounds: Option<&'a Bounds>,
    w: &'a [f32; DIRECTIONS],
}

impl TwoLevel<'_> {
    /// The nearest centre by way of the nearest groups (see [`assign`]);
    /// `buf` is scratch.
    fn nearest(&self, x: &[f32; CENTRE], buf: &mut Vec<f32>) -> u32 {
        self.groups.scores(x, self.all_groups.clone(), buf);
        // The PROBE_GROUPS nearest groups, kept sorted by insertion (a
        // padding lane's infinite score is never inserted).
        let mut near = [(f32::INFINITY, usize::MAX); PROBE_GROUPS];
        for (j, &d) in buf.iter().enumerate() {
            if d < near[PROBE_GROUPS - 1].0 {
                let mut i = PROBE_GROUPS - 1;
                while i > 0 && near[i - 1].0 > d {
                    near[i] = near[i - 1];
                    i -= 1;
                }
                near[i] = (d, j);
            }
        }
        // The nearest groups' centres in turn, nearest group first.
        let mut best = (f32::INFINITY, 0u32);
        let Some(bounds) = self.bounds else {
            for &(_, j) in near.iter().filter(|n| n.1 != usize::MAX) {
                self.centres
                    .nearest(x, self.members[j].clone(), buf, &mut best);
            }
            return best.1;
        };
        let p = bounds.project(x);
        let norm: f32 = (0..CENTRE)
            .map(|i| self.w[i % DIRECTIONS] * x[i] * x[i])
            .sum();
        let base = p.iter().map(|v| v * v).sum::<f32>() - norm;
        let slack = BOUND_SLACK * (1.0 + norm);
        for &(_, j) in near.iter().filter(|n| n.1 != usize::MAX) {
            #[cfg(target_arch = "x86_64")]
            if self.centres.avx2 {
                // SAFETY: `avx2` is set only where the CPU has AVX2 and FMA.
                unsafe {
                    bounded_nearest_avx2(
                        self.centres,
                        bounds,
                        x,
                        (&p, base, slack),
                        self.members[j].clone(),
                        &mut best,
                    )
                };
                continue;
            }
            for b in self.members[j].clone() {
                // Nothing in the block can score below the best so far.
                if bounds.lowest(&p, base, b) > best.0 + slack {
                    continue;
                }
                self.centres.nearest(x, b..b + 1, buf, &mut best);
            }
        }
        best.1
    }
}

/// Fits [`cell_count`] cell centres on an even sample of `codes` and
/// assigns every code to one ([`assign`]). Returns the centres and each
/// item's cell.
pub fn fit_and_assign(codes: &[u8], w: &[f32; DIRECTIONS]) -> (Vec<f32>, Vec<u32>) {
    fit_and_assign_cells(codes, w, cell_count(codes.len() / CODE_BYTES))
}

/// [`fit_and_assign`] with `cells` centres (at least 1, at most
/// [`MAX_CELLS`] and the item count): to measure how the search depends on
/// the count (`examples/cell_counts.rs`).
pub fn fit_and_assign_cells(
    codes: &[u8],
    w: &[f32; DIRECTIONS],
    cells: usize,
) -> (Vec<f32>, Vec<u32>) {
    let n = codes.len() / CODE_BYTES;
    let k = cells.min(n).clamp(1, MAX_CELLS);
    if k <= 1 {
        let centre = vec![0.0; CENTRE];
        return (centre, vec![0; n]);
    }
    let step = (n / (k * SAMPLE_PER_CELL)).max(1);
    let sample: Vec<[f32; CENTRE]> = (0..n)
        .step_by(step)
        .map(|i| unit(&codes[i * CODE_BYTES..][..CODE_BYTES]))
        .collect();
    let centres = kmeans(&sample, k, w);
    let of = assign(
        n,
        |i| unit(&codes[i * CODE_BYTES..][..CODE_BYTES]),
        &centres,
        w,
    );
    (centres, of)
}

/// The directions a code has: bit `k` set when direction `k` is not all
/// zeros (the scan's own test of a missing direction).
pub fn pattern_of(c: &[u8]) -> u32 {
    (0..DIRECTIONS)
        .filter(|&k| c[k] != 0 || c[DIRECTIONS + k] != 0 || c[2 * DIRECTIONS + k] != 0)
        .fold(0, |p, k| p | 1 << k)
}

/// A code's radius about a centre: its weighted mean chord to the centre
/// in code units, by section 2's base weights over the code's own
/// directions, each chord taken as the scan takes it (the code's bytes
/// against 127 times the centre); 0 for a code with no direction.
pub fn radius(c: &[u8], centre: &[f32]) -> f32 {
    let w = crate::descriptor::base_weights();
    let (mut num, mut den) = (0.0f32, 0.0f32);
    for k in 0..DIRECTIONS {
        let v = [0, 1, 2].map(|j| c[j * DIRECTIONS + k] as i8 as f32);
        if v == [0.0; 3] {
            continue;
        }
        let e: f32 = (0..3)
            .map(|j| (centre[j * DIRECTIONS + k] * SCALE - v[j]).powi(2))
            .sum();
        num += w[k] * e.sqrt();
        den += w[k];
    }
    if den > 0.0 { num / den } else { 0.0 }
}

/// A radius as the byte the index stores: `ceil(2 r)` with a margin for
/// the rounding of the sums, so that half the byte is never below the
/// radius; [`FAR_RADIUS`] for any radius past the bytes.
pub fn radius_byte(r: f32) -> u8 {
    let b = (r * RADIUS_STEPS * (1.0 + 1e-5) + 1e-3).ceil();
    if b < FAR_RADIUS as f32 {
        b as u8
    } else {
        FAR_RADIUS
    }
}

/// Cells as the index stores them ([`arrange`]): the cells, each item's
/// row among the codes arranged, and each item's radius byte.
pub struct Arranged {
    pub cells: Cells,
    /// Item `i` is row `rows[i]` of the codes arranged.
    pub rows: Vec<u32>,
    /// Item `i`'s [`radius_byte`] about its cell's centre.
    pub radii: Vec<u8>,
}

/// The order the index stores `codes` in, by their cells `of`: cell by
/// cell; within a cell by pattern of present directions ([`pattern_of`]),
/// then by [`radius_byte`] about the centre, then by row (the rows are in
/// gid order); one run a pattern a cell.
pub fn arrange(codes: &[u8], centres: Vec<f32>, of: &[u32]) -> Arranged {
    let n = of.len();
    let k = centres.len() / CENTRE;
    // Each row's pattern above its radius byte.
    let meta: Vec<u32> = of
        .par_iter()
        .enumerate()
        .map(|(r, &c)| {
            let code = &codes[r * CODE_BYTES..][..CODE_BYTES];
            let centre = &centres[c as usize * CENTRE..][..CENTRE];
            pattern_of(code) << 8 | radius_byte(radius(code, centre)) as u32
        })
        .collect();
    // A counting sort by cell, each row's sort key in its place.
    let mut offsets = vec![0u32; k + 1];
    for &c in of {
        offsets[c as usize + 1] += 1;
    }
    for c in 0..k {
        offsets[c + 1] += offsets[c];
    }
    let mut next = offsets.clone();
    let mut keyed = vec![0u64; n];
    for (r, &c) in of.iter().enumerate() {
        keyed[next[c as usize] as usize] = (meta[r] as u64) << 32 | r as u64;
        next[c as usize] += 1;
    }
    drop((meta, next));
    // Each cell's rows by pattern, radius and row (every key distinct).
    let mut pieces = Vec::with_capacity(k);
    let mut rest = &mut keyed[..];
    for c in 0..k {
        let (piece, after) =
            std::mem::take(&mut rest).split_at_mut((offsets[c + 1] - offsets[c]) as usize);
        pieces.push(piece);
        rest = after;
    }
    pieces.into_par_iter().for_each(|p| p.sort_unstable());
    let mut first_run = Vec::with_capacity(k + 1);
    let (mut run_starts, mut patterns) = (Vec::new(), Vec::new());
    for c in 0..k {
        first_run.push(patterns.len() as u32);
        let mut last = None;
        for i in offsets[c]..offsets[c + 1] {
            let p = (keyed[i as usize] >> 40) as u32;
            if last != Some(p) {
                run_starts.push(i);
                patterns.push(p);
                last = Some(p);
            }
        }
    }
    first_run.push(patterns.len() as u32);
    run_starts.push(n as u32);
    let rows = keyed.par_iter().map(|&x| x as u32).collect();
    let radii = keyed.par_iter().map(|&x| (x >> 32) as u8).collect();
    Arranged {
        cells: Cells {
            centres,
            offsets,
            first_run,
            run_starts,
            patterns,
        },
        rows,
        radii,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::descriptor::base_weights;

    /// Cells hold about sqrt(n) items up to a million, then about
    /// CELL_ITEMS each, so a far scan of FAR_SCAN_CELLS mean cells covers
    /// about the same frames beyond a million; and never more than the
    /// reader accepts.
    #[test]
    fn cells_are_the_square_root_then_a_fixed_size() {
        for (n, cells) in [
            (0, 1),
            (1, 1),
            (10_000, 100),
            (250_000, 500),
            (1_000_000, 1000),
            (1_012_410, 1012),
            (1_363_232, 1363),
            (10_027_680, 10_027),
            (16_384_000, MAX_CELLS),
            (100_000_000, MAX_CELLS),
        ] {
            assert_eq!(cell_count(n), cells, "{n} items");
        }
        // The size of a cell, by the far scan's rule, stays within a few
        // percent of CELL_ITEMS from 1M to 16M items.
        for n in [1_000_000, 2_000_000, 4_100_000, 10_000_000, 16_000_000] {
            let size = n / cell_count(n);
            assert!((CELL_ITEMS..CELL_ITEMS + 30).contains(&size), "{n}: {size}");
        }
    }

    /// `n` random poses' codes as unit coordinates (points to assign).
    fn unit_poses(rng: &mut crate::variants::Rng, n: usize) -> Vec<[f32; CENTRE]> {
        (0..n).map(|_| unit(&encode_code(&pose(rng)))).collect()
    }

    fn pose(rng: &mut crate::variants::Rng) -> Directions {
        std::array::from_fn(|_| {
            Vec3::new(
                rng.range(-1.0, 1.0) as f32,
                rng.range(-1.0, 1.0) as f32,
                rng.range(-1.0, 1.0) as f32,
            )
            .normalize_or_zero()
        })
    }

    #[test]
    fn codes_round_trip_turned_to_the_hip_line() {
        let mut rng = crate::variants::Rng::new(11);
        for _ in 0..200 {
            let mut d = pose(&mut rng);
            d[3] = Vec3::ZERO;
            let back = decode_code(&encode_code(&d));
            let turned = hip_turned(&d);
            assert_eq!(back[3], Vec3::ZERO);
            for (a, b) in turned.iter().zip(&back) {
                // Half a step in each coordinate: sqrt(3) / 254 before
                // normalising.
                assert!(a.distance(*b) <= 0.0069, "{a} {b}");
            }
            assert!(back[HIP_LINE].z.abs() < 0.01 && back[HIP_LINE].x > 0.0);
        }
    }

    /// The offset to a centre that is the query's own pose turned further
    /// about the vertical brings the query onto it: the centre's score at
    /// the hip turn of the query turned by that offset is about zero, and
    /// no turn of a dense search (0.1 degrees apart) scores it lower.
    #[test]
    fn the_offset_to_a_centre_turns_the_query_onto_it() {
        let mut rng = crate::variants::Rng::new(31);
        let w = base_weights();
        for _ in 0..50 {
            let d = pose(&mut rng);
            let extra = rng.range(-40.0, 40.0) as f32;
            // Not through `encode_code`, which would turn it back.
            let t = turned(&hip_turned(&d), extra.to_radians());
            let mut centre = [0.0f32; CENTRE];
            for (k, v) in t.iter().enumerate() {
                (
                    centre[k],
                    centre[DIRECTIONS + k],
                    centre[2 * DIRECTIONS + k],
                ) = (v.x, v.y, v.z);
            }
            let off = offset_to_centre(&d, &w, &centre);
            let at = |o: f32| ChordQuery::turned_by(&d, &w, o).centre_turns(&centre)[HIP];
            let best = (-900..=900)
                .map(|t| at((t as f32 / 10.0).to_radians()))
                .fold(f32::INFINITY, f32::min);
            assert!(at(off) < 1e-3, "{} at {off} for {extra}", at(off));
            assert!(
                at(0.0) > 1e-3 || extra.abs() < 1.0,
                "{extra}: turned at all"
            );
            assert!(at(off) <= best + 0.002, "{} against {best}", at(off));
        }
    }

    /// Of several centres, the turn onto the one the query comes nearest
    /// turned: a dense search over every centre and turn (0.1 degrees
    /// apart) finds none nearer, and the query's own pose turned, put
    /// anywhere among other poses' centres, is the one found.
    #[test]
    fn the_query_turns_onto_the_centre_it_comes_nearest() {
        let mut rng = crate::variants::Rng::new(37);
        let w = base_weights();
        let as_centre = |t: &Directions| {
            let mut c = [0.0f32; CENTRE];
            for (k, v) in t.iter().enumerate() {
                (c[k], c[DIRECTIONS + k], c[2 * DIRECTIONS + k]) = (v.x, v.y, v.z);
            }
            c
        };
        assert!(nearest_turned(&pose(&mut rng), &w, std::iter::empty()).is_none());
        for round in 0..20 {
            let d = pose(&mut rng);
            let mut centres: Vec<[f32; CENTRE]> = (0..5)
                .map(|_| {
                    let extra = rng.range(-90.0, 90.0) as f32;
                    as_centre(&turned(&hip_turned(&pose(&mut rng)), extra.to_radians()))
                })
                .collect();
            let own = round % (centres.len() + 1);
            let extra = rng.range(-40.0, 40.0) as f32;
            centres.insert(own, as_centre(&turned(&hip_turned(&d), extra.to_radians())));
            let (score, offset) = nearest_turned(&d, &w, centres.iter().map(|c| &c[..])).unwrap();
            let at = |o: f32, c: &[f32]| squared_chords(&d, &w, c, o);
            let dense = centres
                .iter()
                .flat_map(|c| (-1800..1800).map(move |t| (t, c)))
                .map(|(t, c)| at((t as f32 / 10.0).to_radians(), c))
                .fold(f32::INFINITY, f32::min);
            assert!(score <= dense + 0.002, "{score} against {dense}");
            assert!(
                (at(offset, &centres[own]) - score).abs() < 1e-4,
                "{round}: not its own"
            );
            assert!(score < 1e-3, "{score}");
        }
    }

    /// The angles (about the up axis) of a query's [`LINES`] when turned
    /// `offset` past its hip line: the turns, then its own hip line.
    fn line_angles(d: &Directions, offset: f32) -> Vec<f32> {
        let mut a: Vec<f32> = TURNS_DEGREES
            .iter()
            .map(|e| hip_turn(d) + offset + e.to_radians())
            .collect();
        a.push(hip_turn(d));
        assert_eq!(a.len(), LINES);
        a
    }

    /// The scan's score against a plain mean chord of the decoded codes,
    /// lowest over the query's turns, and the AVX2 run against the
    /// portable one.
    #[test]
    fn score_is_the_mean_chord_of_the_codes() {
        let mut rng = crate::variants::Rng::new(5);
        let w = base_weights();
        let codes: Vec<u8> = (0..300)
            .flat_map(|i| {
                let mut d = pose(&mut rng);
                if i % 5 == 0 {
                    d[7] = Vec3::ZERO;
                }
                encode_code(&d)
            })
            .collect();
        for _ in 0..20 {
            let mut qd = pose(&mut rng);
            qd[2] = Vec3::ZERO;
            let offset = (rng.range(-40.0, 40.0) as f32).to_radians();
            let q = ChordQuery::turned_by(&qd, &w, offset);
            // The query at each line, by glam's rotation matrix.
            let turned: Vec<Directions> = line_angles(&qd, offset)
                .into_iter()
                .map(|a| {
                    let r = glam::Mat3::from_rotation_y(a);
                    qd.map(|v| r * v)
                })
                .collect();
            let mut fast = Vec::new();
            q.score_run(&codes, &mut fast);
            let mut plain = Vec::new();
            q.score_run_portable(&codes, &mut plain);
            let (mut fast_hip, mut plain_hip) = (Vec::new(), Vec::new());
            q.score_run_at_hip(&codes, &mut fast_hip);
            q.score_run_at_hip_portable(&codes, &mut plain_hip);
            for (i, c) in codes.chunks_exact(CODE_BYTES).enumerate() {
                let p: Directions = std::array::from_fn(|k| {
                    Vec3::new(
                        c[k] as i8 as f32,
                        c[DIRECTIONS + k] as i8 as f32,
                        c[2 * DIRECTIONS + k] as i8 as f32,
                    ) / SCALE
                });
                let at_turn: Vec<f32> = turned
                    .iter()
                    .map(|qt| {
                        let (mut num, mut den) = (0.0, 0.0);
                        for k in 0..DIRECTIONS {
                            if qt[k] != Vec3::ZERO && p[k] != Vec3::ZERO {
                                num += w[k] * qt[k].distance(p[k]);
                                den += w[k];
                            }
                        }
                        num / den
                    })
                    .collect();
                let want = at_turn.iter().copied().fold(f32::INFINITY, f32::min);
                assert!((fast[i] - want).abs() < 1e-4, "{} vs {want}", fast[i]);
                assert!((fast[i] - plain[i]).abs() < 1e-5);
                // The middle turn and the own hip line alone.
                assert_eq!(TURNS_DEGREES[HIP], 0.0);
                let want = at_turn[HIP].min(at_turn[OWN]);
                assert!(
                    (fast_hip[i] - want).abs() < 1e-4,
                    "{} vs {want}",
                    fast_hip[i]
                );
                assert!((fast_hip[i] - plain_hip[i]).abs() < 1e-5);
                assert!(fast_hip[i] >= fast[i] - 1e-6);
            }
        }
    }

    /// The AVX2 scan, which scores codes eight at a time and the rest one
    /// by one, against the portable loop for every count of codes across
    /// three blocks, at every line and at the middle turn and own hip line
    /// alone; among them codes with no direction (and so none on both
    /// sides), whose score is infinite, and some without one the query
    /// has.
    #[test]
    fn the_blocked_scan_is_the_portable_scan_for_every_count() {
        let mut rng = crate::variants::Rng::new(21);
        let w = base_weights();
        let codes: Vec<u8> = (0..27)
            .flat_map(|i| {
                let mut d = pose(&mut rng);
                if i % 7 == 3 {
                    d = [Vec3::ZERO; DIRECTIONS];
                } else if i % 4 == 1 {
                    d[5] = Vec3::ZERO;
                }
                encode_code(&d)
            })
            .collect();
        let mut qd = pose(&mut rng);
        qd[9] = Vec3::ZERO;
        let q = ChordQuery::turned_by(&qd, &w, 0.3);
        for (n, set) in (0..=27).flat_map(|n| [(n, EVERY_TURN), (n, HIP_TURN)]) {
            let run = &codes[..n * CODE_BYTES];
            let (mut fast, mut plain) = (Vec::new(), Vec::new());
            if set == HIP_TURN {
                q.score_run_at_hip(run, &mut fast);
                q.score_run_at_hip_portable(run, &mut plain);
            } else {
                q.score_run(run, &mut fast);
                q.score_run_portable(run, &mut plain);
            }
            assert_eq!(fast.len(), n);
            for ((a, b), i) in fast.iter().zip(&plain).zip(0..) {
                if i % 7 == 3 {
                    assert_eq!((*a, *b), (f32::INFINITY, f32::INFINITY), "code {i} of {n}");
                } else {
                    assert!(
                        b.is_finite() && (a - b).abs() < 1e-5,
                        "code {i} of {n}: {a} vs {b}"
                    );
                }
            }
        }
    }

    /// Lane `i` of the reduction is the sum of vector `i`'s lanes.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn sum_lanes8_adds_up_each_vector() {
        if !avx2_fma() {
            return;
        }
        use std::arch::x86_64::*;
        let rows: [[f32; 8]; BLOCK] =
            std::array::from_fn(|i| std::array::from_fn(|j| (i * 8 + j) as f32 + 0.25 * j as f32));
        // SAFETY: the CPU has AVX2 and FMA; each load reads one row of 8.
        let got = unsafe {
            let v = rows.map(|r| _mm256_loadu_ps(r.as_ptr()));
            let mut out = [0.0f32; BLOCK];
            _mm256_storeu_ps(out.as_mut_ptr(), sum_lanes8(&v));
            out
        };
        let want: [f32; BLOCK] = rows.map(|r| r.iter().sum());
        assert_eq!(got, want);
    }

    /// The far scan of `items`, plainly: the best `n` by the score at
    /// every line, ties by item.
    fn plain_scan(q: &ChordQuery, codes: &[u8], items: &[u32], n: usize) -> Vec<(f32, u32)> {
        let code = |it: u32| &codes[it as usize * CODE_BYTES..][..CODE_BYTES];
        best(items.iter().map(|&it| (q.score(code(it)), it)).collect(), n)
    }

    /// The codes `raw` (rows) as the index stores them by their cells
    /// `of` ([`arrange`]): the cells, the codes in item order and their
    /// radius bytes.
    fn arranged(raw: &[u8], centres: Vec<f32>, of: &[u32]) -> (Cells, Vec<u8>, Vec<u8>) {
        let a = arrange(raw, centres, of);
        let codes = a
            .rows
            .iter()
            .flat_map(|&r| raw[r as usize * CODE_BYTES..][..CODE_BYTES].to_vec())
            .collect();
        (a.cells, codes, a.radii)
    }

    /// The cell scan with every cell scanned is the exhaustive ranking at
    /// every line; every item lands in exactly one cell.
    #[test]
    fn scanning_every_cell_is_the_exhaustive_ranking() {
        let mut rng = crate::variants::Rng::new(9);
        let w = base_weights();
        let n = 3000;
        let raw: Vec<u8> = (0..n).flat_map(|_| encode_code(&pose(&mut rng))).collect();
        let (centres, of) = fit_and_assign(&raw, &w);
        let k = centres.len() / CENTRE;
        assert!(k > 10 && of.iter().all(|&c| (c as usize) < k));
        // Items stored cell by cell, as the index stores them.
        let (cells, codes, radii) = arranged(&raw, centres, &of);
        for _ in 0..10 {
            let q = ChordQuery::turned_by(&pose(&mut rng), &w, 0.25);
            let got = nearest_by_chords(&q, &cells, &codes, &radii, n, 50);
            let mut all = Vec::new();
            q.score_run_portable(&codes, &mut all);
            let every: Vec<u32> = (0..n as u32).collect();
            let want = plain_scan(&q, &codes, &every, 50);
            assert_eq!(got.len(), 50);
            for (g, w) in got.iter().zip(&want) {
                assert!((g.0 - w.0).abs() < 1e-5, "{g:?} {w:?}");
            }
            // The same as the blocked scan's scores of every item ranked.
            let full = best(all.iter().copied().zip(0u32..).collect(), 50);
            assert!(got.iter().zip(&full).all(|(g, f)| (g.0 - f.0).abs() < 1e-5));
            // A partial scan scores at least the share asked for: the
            // cells in order until they hold it.
            let part = nearest_by_chords(&q, &cells, &codes, &radii, n / 10, 50);
            let mut taken: Vec<u32> = Vec::new();
            for c in q.cell_order(&cells) {
                if taken.len() >= n / 10 {
                    break;
                }
                taken.extend(cells.items(c as usize).map(|it| it as u32));
            }
            assert!(taken.len() < n);
            let want = plain_scan(&q, &codes, &taken, 50);
            assert_eq!(part.len(), 50);
            for (p, w) in part.iter().zip(&want) {
                assert!((p.0 - w.0).abs() < 1e-5, "{p:?} {w:?}");
            }
            assert!(part.iter().zip(&full).all(|(p, f)| p.0 >= f.0 - 1e-6));
            // The cells put in order only as far as the scan takes give
            // what the whole order gives.
            for scan in [0, 1, n / 100, n / 10, n / 3, n] {
                assert_eq!(
                    nearest_by_chords(&q, &cells, &codes, &radii, scan, 50),
                    nearest_in_order(&q, &cells, &codes, &radii, &q.cell_order(&cells), scan, 50)
                        .into_sorted(),
                    "scan {scan}"
                );
            }
            // The best few of a scan are the first of its best many (what
            // a far query's shallow ranking rests on, `query::cell_rounds`;
            // its scan covers more than the many, so both take the same
            // cells).
            for scan in [2 * n / 3, n] {
                let many = nearest_by_chords(&q, &cells, &codes, &radii, scan, 1600);
                for few in [1, 16, 50, 400] {
                    let got = nearest_by_chords(&q, &cells, &codes, &radii, scan, few);
                    assert_eq!(got.len(), few);
                    for (g, m) in got.iter().zip(&many) {
                        assert!(
                            g.1 == m.1 && (g.0 - m.0).abs() < 1e-5,
                            "scan {scan} few {few}: {g:?} {m:?}"
                        );
                    }
                }
            }
            // The cells' order is by the centres' scores; the probe is the
            // lowest score over the first cells' items, plainly.
            let order = q.cell_order(&cells);
            let by_centre: Vec<f32> = order
                .iter()
                .map(|&c| q.score_centre(cells.centre(c as usize)))
                .collect();
            assert!(by_centre.windows(2).all(|p| p[0] <= p[1] + 1e-5));
            for first in [1, 3, k] {
                let lowest = order[..first]
                    .iter()
                    .flat_map(|&c| cells.items(c as usize))
                    .map(|it| all[it])
                    .fold(f32::INFINITY, f32::min);
                for (bar, within) in [(lowest - 1e-4, false), (lowest + 1e-4, true)] {
                    let got = any_within(&q, &cells, &codes, &order[..first], bar);
                    assert_eq!(got, within, "first {first}, lowest {lowest}");
                }
            }
        }
    }

    /// The far scan skipping runs by the triangle inequality keeps what a
    /// scan of every item at every line keeps: clustered
    /// codes (so that it skips), some with directions missing (so that
    /// cells hold runs of several patterns), queries near and far, with
    /// the base weights and with group weights of their own.
    #[test]
    fn the_bounded_scan_keeps_the_lowest_of_every_item() {
        let mut rng = crate::variants::Rng::new(23);
        let base = base_weights();
        let centres: Vec<Directions> = (0..40).map(|_| pose(&mut rng)).collect();
        let near = |rng: &mut crate::variants::Rng, d: &Directions, by: f64| -> Directions {
            d.map(|v| {
                let e = Vec3::new(
                    rng.range(-by, by) as f32,
                    rng.range(-by, by) as f32,
                    rng.range(-by, by) as f32,
                );
                (v + e).normalize_or_zero()
            })
        };
        let n = 8000;
        let raw: Vec<u8> = (0..n)
            .flat_map(|i| {
                // Some near their centre, some far: the bar cuts cells.
                let by = [0.05, 0.15, 0.3, 0.5][i / centres.len() % 4];
                let mut d = near(&mut rng, &centres[i % centres.len()], by);
                // Three of the 16 directions missing in some codes.
                for k in [3, 7, 12] {
                    if (i / 7 + k) % 5 == 0 {
                        d[k] = Vec3::ZERO;
                    }
                }
                encode_code(&d)
            })
            .collect();
        let (mut fitted, mut of) = fit_and_assign(&raw, &base);
        // And cells of their own, for queries of one pose: one cell
        // exactly at its own hip line, of loose copies and more than a
        // worker takes at a time, which such a query scans first and
        // sets its bar by; then, at each turn of such a query turned by
        // each of the offsets the cases take and at its own hip line (one
        // degree further), cells of close copies. Those score lower at their turn than the first
        // cell's copies do, and far higher at the other lines: a bound at
        // fewer lines than every one would skip them.
        let turned_pose = pose(&mut rng);
        let offsets = [0.0, 0.2, -0.5];
        let mut raw = raw;
        let mut cell_of = |at: f32, count: usize, by: f64, rng: &mut crate::variants::Rng| {
            let r = glam::Mat3::from_rotation_y(at);
            let centre = turned_pose.map(|v| r * v);
            let cell = (fitted.len() / CENTRE) as u32;
            fitted.extend((0..3).flat_map(|j| centre.map(|v| v[j])));
            for _ in 0..count {
                raw.extend(encode_code(&near(rng, &centre, by)));
                of.push(cell);
            }
        };
        cell_of(hip_turn(&turned_pose), PASS_CHUNK + 100, 0.1, &mut rng);
        for offset in offsets {
            for a in &line_angles(&turned_pose, offset)[..TURNS] {
                cell_of(a + 1f32.to_radians(), 100, 0.01, &mut rng);
            }
        }
        cell_of(
            hip_turn(&turned_pose) + 1f32.to_radians(),
            100,
            0.01,
            &mut rng,
        );
        let n = of.len();
        let (cells, codes, radii) = arranged(&raw, fitted, &of);
        assert!(cells.runs_tile_the_cells());
        assert!(
            cells.patterns.len() > cells.len(),
            "cells of several patterns"
        );
        let every: Vec<u32> = (0..cells.len() as u32).collect();
        let mut skipped = 0;
        for case in 0..24 {
            let mut w = base;
            if case % 3 == 1 {
                // Group weights of its own: a few directions weigh far
                // more than the base weights the radii are taken by.
                for (k, x) in w.iter_mut().enumerate() {
                    *x *= [0.2, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 20.0][k % 8];
                }
            }
            let mut d = if case % 4 == 2 {
                turned_pose
            } else if case % 2 == 0 {
                near(&mut rng, &centres[case % centres.len()], 0.1)
            } else {
                pose(&mut rng)
            };
            if case % 4 == 3 {
                d[5] = Vec3::ZERO;
            }
            // Turned off its hip line: the bound holds at every line.
            let q = ChordQuery::turned_by(&d, &w, offsets[case % 3]);
            let order = q.cell_order(&cells);
            let mut all = Vec::new();
            q.score_run_portable(&codes, &mut all);
            // On one worker, which skips as a query's scan of many more
            // cells would; and on the tests' pool, whose workers can take
            // this few cells all before a bar is set.
            for (first, workers) in [50, 400, 2000].into_iter().flat_map(|f| [(f, 1), (f, 0)]) {
                let pass = if workers == 1 {
                    let one = rayon::ThreadPoolBuilder::new()
                        .num_threads(1)
                        .build()
                        .unwrap();
                    let pass =
                        one.install(|| bounded_scan(&q, &cells, &codes, &radii, &order, first));
                    skipped += n - pass.scored;
                    pass
                } else {
                    bounded_scan(&q, &cells, &codes, &radii, &order, first)
                };
                let mut got = keep_lowest(&pass.keys, first);
                got.sort_unstable();
                let got: Vec<(f32, u32)> = got.into_iter().map(from_order_key).collect();
                let want = best(all.iter().copied().zip(0u32..).collect(), first);
                assert_eq!(got.len(), first);
                for (g, w) in got.iter().zip(&want) {
                    assert!(
                        (g.0 - w.0).abs() < 1e-5,
                        "case {case}, first {first}: {g:?} {w:?}"
                    );
                }
                // Every item clearly below the first-th score is kept.
                let bar = want[first - 1].0 - 1e-5;
                let kept: std::collections::HashSet<u32> = got.iter().map(|g| g.1).collect();
                for &(d, it) in &want {
                    assert!(
                        d >= bar || kept.contains(&it),
                        "case {case}: item {it} at {d}"
                    );
                }
                // And the whole scan ranks as the every-item scan does.
                let scan =
                    lowest_of_cells(&q, &cells, &codes, &radii, &every, first / 4).into_sorted();
                let plain = plain_scan(&q, &codes, &(0..n as u32).collect::<Vec<_>>(), first / 4);
                for (g, w) in scan.iter().zip(&plain) {
                    assert!((g.0 - w.0).abs() < 1e-5, "case {case}: {g:?} {w:?}");
                }
            }
        }
        // The bound skipped items (else the test shows nothing): 104,647
        // of 576,000 when written.
        assert!(skipped > 24 * 3 * n / 10, "skipped {skipped}");
    }

    /// A code's radius byte is never below twice its radius, and a radius
    /// past the bytes is the far byte.
    #[test]
    fn radius_bytes_round_up() {
        let mut rng = crate::variants::Rng::new(5);
        for _ in 0..10_000 {
            let r = rng.range(0.0, 130.0) as f32;
            let b = radius_byte(r);
            assert!(b == FAR_RADIUS || b as f32 >= RADIUS_STEPS * r, "{r} {b}");
            assert!(
                b as f32 <= RADIUS_STEPS * r + 1.01 || b == FAR_RADIUS,
                "{r} {b}"
            );
        }
        assert_eq!(radius_byte(0.0), 1);
        assert_eq!(radius_byte(127.5), FAR_RADIUS);
        assert_eq!(radius_byte(f32::INFINITY), FAR_RADIUS);
    }

    /// The cells put in order only as far as asked are, for any sequence
    /// of asks, the first cells of the plain order: centre scores sorted,
    /// ties by cell (some centres repeated, so that ties occur).
    #[test]
    fn cells_put_in_order_as_far_as_asked_are_the_sorted_prefix() {
        let mut rng = crate::variants::Rng::new(17);
        let w = base_weights();
        let k = 300;
        let mut centres: Vec<f32> = Vec::new();
        for c in 0..k {
            if c % 10 == 9 {
                let again = centres[(c - 5) * CENTRE..][..CENTRE].to_vec();
                centres.extend(again);
            } else {
                let d = pose(&mut rng);
                centres.extend((0..3).flat_map(|j| d.map(|v| v.to_array()[j])));
            }
        }
        let cells = Cells::unarranged(centres, (0..=k as u32).collect());
        for asks in [
            vec![0, 1, 4, 2, 50, 49, 299, 300, 400],
            vec![300],
            vec![7, 7, 150],
        ] {
            let q = ChordQuery::new(&pose(&mut rng), &w);
            let mut plain: Vec<(f32, u32)> = (0..k as u32)
                .map(|c| (q.score_centre(cells.centre(c as usize)), c))
                .collect();
            plain.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let plain: Vec<u32> = plain.into_iter().map(|x| x.1).collect();
            let mut order = CellOrder::new(&q, &cells);
            for m in asks {
                assert_eq!(order.first(m), &plain[..m.min(k)], "first {m}");
            }
            assert_eq!(q.cell_order(&cells), plain);
        }
    }

    /// The integer keys order floats as `total_cmp` does, and give them back.
    #[test]
    fn total_order_bits_order_as_total_cmp() {
        let mut v = vec![
            f32::NEG_INFINITY,
            -1.5,
            -0.0,
            0.0,
            1e-40,
            0.25,
            1.0,
            f32::MAX,
            f32::INFINITY,
            f32::NAN,
            -f32::NAN,
        ];
        let mut rng = crate::variants::Rng::new(4);
        v.extend((0..500).map(|_| f32::from_bits(rng.next_u64() as u32)));
        for a in &v {
            assert_eq!(
                from_total_order_bits(total_order_bits(*a)).to_bits(),
                a.to_bits()
            );
            for b in &v {
                assert_eq!(
                    total_order_bits(*a).cmp(&total_order_bits(*b)),
                    a.total_cmp(b),
                    "{a} {b}"
                );
            }
        }
    }

    /// The lowest keys of pieces ([`keep_lowest`], as the far scan keeps
    /// them) are `best` of all: with many equal scores (ties with the
    /// bar), NaNs, and every `n` from none to more than the items; put in
    /// order whole, or range by range as far as asked (from 1 item to past
    /// the end), they are `best`'s order.
    #[test]
    fn the_lowest_kept_are_the_best_of_all() {
        let mut rng = crate::variants::Rng::new(3);
        for round in 0..40 {
            let len = [0, 1, 700, 5000][round % 4];
            let all: Vec<(f32, u32)> = (0..len)
                .map(|i| {
                    let r = rng.next_u64();
                    let d = if r.is_multiple_of(97) {
                        f32::NAN
                    } else {
                        // Few distinct values: many ties.
                        (r % 50) as f32 / 7.0
                    };
                    (d, (i as u32).wrapping_mul(2_654_435_761))
                })
                .collect();
            let keys: Vec<u64> = all.iter().map(|&(d, it)| order_key(d, it)).collect();
            let pieces: Vec<Vec<u64>> = keys.chunks(333).map(<[u64]>::to_vec).collect();
            let kept = |n: usize| Ranked {
                keys: keep_lowest(&pieces, n),
                done: 0,
            };
            for n in [0, 1, 10, 511, 600, 2000, 6000] {
                let same = |g: &[(f32, u32)], w: &[(f32, u32)]| {
                    assert_eq!(g.len(), w.len(), "len {len}, n {n}");
                    for (g, w) in g.iter().zip(w) {
                        assert!(g.0.total_cmp(&w.0).is_eq() && g.1 == w.1, "{g:?} {w:?}");
                    }
                };
                let want = best(all.clone(), n);
                let mut ranked = kept(n);
                let mut asked = Vec::new();
                let mut from = 0;
                for to in [1, 3, 3, 100, 101, 250, 6001, 7000] {
                    asked.extend(ranked.range(from, to));
                    from = to.max(from);
                }
                same(&asked, &want);
                // Asked again from the start, and out of turn.
                same(&ranked.range(0, 2), &want[..want.len().min(2)]);
                same(&kept(n).into_sorted(), &want);
            }
        }
    }

    /// The lowest `m` keys of pieces, against a sort of them all: random
    /// keys, and keys laid out so that the every-16th sample misses the
    /// lowest (its bar then holds too few, and the selection runs on all).
    #[test]
    fn keep_lowest_is_the_sorted_prefix() {
        let mut rng = crate::variants::Rng::new(12);
        for round in 0..12 {
            let len: usize = [0, 1, 17, 3000][round % 4];
            let mut keys: Vec<u64> = (0..len as u64)
                .map(|i| (rng.next_u64() >> 40) << 32 | i)
                .collect();
            if round >= 8 {
                // The lowest keys all where the sample looks: its bar is
                // then below the m-th key.
                keys.sort_unstable();
                let (low, high) = keys.split_at(len.div_ceil(16));
                let (mut l, mut h) = (low.iter(), high.iter());
                keys = (0..len)
                    .filter_map(|i| if i % 16 == 0 { l.next() } else { h.next() })
                    .copied()
                    .collect();
                assert_eq!(keys.len(), len);
            }
            let pieces: Vec<Vec<u64>> = keys.chunks(700).map(|c| c.to_vec()).collect();
            let mut sorted = keys.clone();
            sorted.sort_unstable();
            for m in [0, 1, 5, 100, 2999, 3000, 4000] {
                let mut got = keep_lowest(&pieces, m);
                got.sort_unstable();
                assert_eq!(got, sorted[..m.min(len)], "len {len}, m {m}, round {round}");
            }
        }
    }

    /// A centre's score, in AVX2 where the CPU has it and portably, against
    /// the weighted mean chord of the query turned by glam's rotation to
    /// the centre's coordinates (a mean of unit vectors), every direction
    /// of the query counted.
    #[test]
    fn centre_scores_are_the_mean_chord_to_the_centre() {
        let mut rng = crate::variants::Rng::new(11);
        let w = base_weights();
        let centres: Vec<f32> = (0..40)
            .flat_map(|_| {
                let (a, b) = (pose(&mut rng), pose(&mut rng));
                let mut c = [0.0f32; CENTRE];
                for k in 0..DIRECTIONS {
                    let m = (a[k] + b[k]) / 2.0;
                    (c[k], c[DIRECTIONS + k], c[2 * DIRECTIONS + k]) = (m.x, m.y, m.z);
                }
                c
            })
            .collect();
        for _ in 0..10 {
            let mut qd = pose(&mut rng);
            qd[4] = Vec3::ZERO;
            let offset = (rng.range(-40.0, 40.0) as f32).to_radians();
            let q = ChordQuery::turned_by(&qd, &w, offset);
            let mut fast = Vec::new();
            q.score_centres(&centres, &mut fast);
            assert_eq!(fast.len(), 40);
            for (i, c) in centres.chunks_exact(CENTRE).enumerate() {
                let p: Directions = std::array::from_fn(|k| {
                    Vec3::new(c[k], c[DIRECTIONS + k], c[2 * DIRECTIONS + k])
                });
                let want = line_angles(&qd, offset)
                    .into_iter()
                    .map(|a| {
                        let r = glam::Mat3::from_rotation_y(a);
                        let (mut num, mut den) = (0.0, 0.0);
                        for k in 0..DIRECTIONS {
                            if qd[k] != Vec3::ZERO {
                                num += w[k] * (r * qd[k]).distance(p[k]);
                                den += w[k];
                            }
                        }
                        num / den
                    })
                    .fold(f32::INFINITY, f32::min);
                assert!((fast[i] - want).abs() < 1e-4, "{} vs {want}", fast[i]);
                assert!((q.score_centre(c) - want).abs() < 1e-4);
            }
        }
    }

    /// The code's rounding against `f32::round` and `clamp`: every value
    /// near each half step, the ends, beyond them and NaN.
    #[test]
    fn round_to_i8_is_round_then_clamp() {
        let plain = |v: f32| v.round().clamp(-SCALE, SCALE) as i8;
        let mut values = vec![
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            1e9,
            -1e9,
            0.0,
            -0.0,
        ];
        for i in -260..=260 {
            let half = i as f32 * 0.5;
            let mut v = half;
            let mut w = half;
            for _ in 0..4 {
                v = v.next_up();
                w = w.next_down();
                values.extend([v, w]);
            }
            values.push(half);
        }
        for v in values {
            assert_eq!(round_to_i8(v), plain(v), "{v}");
        }
    }

    /// The blocked dot-product form against the plain weighted squared
    /// distance, for lists that do not fill their last block and block
    /// runs of every length around the AVX2 pass; the AVX2 form (where the
    /// CPU has it) equal to the portable one bit for bit.
    #[test]
    fn blocked_scores_are_the_weighted_squared_distance_less_the_point_norm() {
        let mut rng = crate::variants::Rng::new(17);
        let w = base_weights();
        let points = unit_poses(&mut rng, 300);
        let centres: Vec<f32> = points[..100].iter().flatten().copied().collect();
        // Every centre in an order that is not the stored one, then a
        // shorter list repeating some of them.
        let lists: Vec<Vec<u32>> = vec![
            (0..100).map(|c| (c * 37) % 100).collect(),
            (0..37).map(|c| (c * 11) % 100).collect(),
        ];
        let (blocks, ranges) = Blocks::new(&centres, &lists, &w);
        assert_eq!(ranges, vec![0..13, 13..18]);
        let mut portable = Blocks::new(&centres, &lists, &w).0;
        portable.avx2 = false;
        let (mut fast, mut plain) = (Vec::new(), Vec::new());
        for x in &points[100..] {
            let norm: f32 = (0..CENTRE).map(|i| w[i % DIRECTIONS] * x[i] * x[i]).sum();
            for (list, range) in lists.iter().zip(&ranges) {
                blocks.scores(x, range.clone(), &mut fast);
                portable.scores(x, range.clone(), &mut plain);
                assert_eq!(fast.len(), range.len() * BLOCK_LANES);
                assert_eq!(fast, plain);
                for (i, &c) in list.iter().enumerate() {
                    let d2 = weighted_d2(x, &centres[c as usize * CENTRE..][..CENTRE], &w);
                    assert!(
                        (fast[i] + norm - d2).abs() < 1e-4,
                        "{} {d2}",
                        fast[i] + norm
                    );
                }
                assert!(fast[list.len()..].iter().all(|d| *d == f32::INFINITY));
                let mut best = (f32::INFINITY, 0u32);
                blocks.nearest(x, range.clone(), &mut plain, &mut best);
                let want = nearest_of(x, &centres, list, &w);
                let d = |c: u32| weighted_d2(x, &centres[c as usize * CENTRE..][..CENTRE], &w);
                assert!(list.contains(&best.1));
                assert!(d(best.1) <= d(want) + 1e-4);
            }
            // Runs starting and ending inside the first list.
            for start in 0..6 {
                for end in start..start + 7 {
                    blocks.scores(x, start..end, &mut fast);
                    portable.scores(x, start..end, &mut plain);
                    assert_eq!(fast, plain);
                    let mut whole = Vec::new();
                    blocks.scores(x, 0..13, &mut whole);
                    assert_eq!(fast[..], whole[start * BLOCK_LANES..end * BLOCK_LANES]);
                }
            }
        }
    }

    /// The two-level assignment against the exhaustive nearest centre: it
    /// may pick another centre only when the nearest one's group is not
    /// among the point's nearest groups. Uniformly random poses (no
    /// families at all) get the nearest for 0.86 of points, these families
    /// for all (asserted above 0.95).
    #[test]
    fn two_level_assignment_is_almost_always_the_nearest_centre() {
        let mut rng = crate::variants::Rng::new(13);
        let w = base_weights();
        // Poses come in families (a motion's frames): 60 prototypes, each
        // point one of them moved a little.
        let protos: Vec<Directions> = (0..60).map(|_| pose(&mut rng)).collect();
        let points: Vec<[f32; CENTRE]> = (0..6000)
            .map(|i| {
                let d = protos[i % protos.len()].map(|v| {
                    let n = Vec3::new(
                        rng.range(-0.15, 0.15) as f32,
                        rng.range(-0.15, 0.15) as f32,
                        rng.range(-0.15, 0.15) as f32,
                    );
                    (v + n).normalize_or_zero()
                });
                unit(&encode_code(&d))
            })
            .collect();
        let centres = kmeans(&points[..3000], 400, &w);
        let k = centres.len() / CENTRE;
        assert!(k > PLAIN_CENTRES);
        let got = assign(points.len(), |i| points[i], &centres, &w);
        let all: Vec<u32> = (0..k as u32).collect();
        let mut same = 0;
        for (p, &g) in points.iter().zip(&got) {
            let want = nearest_of(p, &centres, &all, &w);
            let d = |c: u32| weighted_d2(p, &centres[c as usize * CENTRE..][..CENTRE], &w);
            assert!(d(g) >= d(want) - 1e-5);
            if d(g) <= d(want) + 1e-6 {
                same += 1;
            }
        }
        let share = same as f64 / points.len() as f64;
        assert!(share > 0.95, "{share}");
        eprintln!("two-level assignment: nearest centre for {share:.3} of points");
        // Skipping blocks by their bounds changes no answer, in AVX2 or
        // not.
        for (bounded, avx2) in [(false, true), (true, false), (false, false)] {
            let other = assign_with(points.len(), |i| points[i], &centres, &w, bounded, avx2);
            assert_eq!(got, other, "bounded {bounded}, avx2 {avx2}");
        }
    }

    /// The bounds are at most the scores: of every centre, for points near
    /// the centres and far from them; and on uniformly random poses (no
    /// families, so bounds prune little) the bounded assignment is the
    /// plain one.
    #[test]
    fn bounds_are_below_the_scores_and_change_no_assignment() {
        let mut rng = crate::variants::Rng::new(29);
        let w = base_weights();
        let points = unit_poses(&mut rng, 3000);
        let centres = kmeans(&points[..1500], 300, &w);
        let k = centres.len() / CENTRE;
        let lists = vec![(0..k as u32).collect::<Vec<_>>()];
        let bounds = Bounds::new(&centres, &lists, &w);
        let (blocks, ranges) = Blocks::new(&centres, &lists, &w);
        let mut scores = Vec::new();
        for x in points.iter().step_by(7) {
            let p = bounds.project(x);
            let norm: f32 = (0..CENTRE).map(|i| w[i % DIRECTIONS] * x[i] * x[i]).sum();
            let base = p.iter().map(|v| v * v).sum::<f32>() - norm;
            blocks.scores(x, ranges[0].clone(), &mut scores);
            for b in ranges[0].clone() {
                let lowest = scores[b * BLOCK_LANES..(b + 1) * BLOCK_LANES]
                    .iter()
                    .fold(f32::INFINITY, |lo, &v| lo.min(v));
                let bound = bounds.lowest(&p, base, b);
                assert!(bound <= lowest + 1e-4, "{bound} {lowest}");
            }
        }
        assert!(k > PLAIN_CENTRES);
        let got = assign_with(points.len(), |i| points[i], &centres, &w, true, true);
        for (bounded, avx2) in [(false, true), (true, false), (false, false)] {
            let other = assign_with(points.len(), |i| points[i], &centres, &w, bounded, avx2);
            assert_eq!(got, other, "bounded {bounded}, avx2 {avx2}");
        }
    }
}
