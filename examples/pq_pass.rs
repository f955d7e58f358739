//! A product-quantised first pass for the far scan, measured before it is
//! built. Each of a code's 16 directions (hip-turned, as the index stores
//! them) is reduced to one byte or a few bits, and a query scores a code
//! by table lookups (the weighted chord from its hip-turned direction to
//! each centre), as an inverted file with product quantisation scores its
//! lists. Two quantisers:
//! - an octahedral grid of `2^B x 2^B` cells a direction (B bits a
//!   coordinate: 16 bytes a code for B = 4, 20 for B = 5, against 48);
//! - 256 centres a direction trained by spherical k-means on 50,000 of
//!   the store's codes (16 bytes a code).
//!
//! Over the frames the search's cell scan covers, for queries of skeletons
//! not in the store: how many of the exhaustive scan's top 10 that the
//! best 6,400 by the mean chord at every turn hold (and, in brackets, of
//! those 6,400's first 400) are among the first `M` of each first pass
//! (the hip turn on the 48-byte codes, as the search does now, then each
//! quantiser's), for `M` of 1, 2, 4 and 8 times 6,400.
//!
//! cargo run --release --example pq_pass -- STORE.redb [QUERIES [SEED [BITS,...]]]
//!
//! (seed 1 gives the evaluation's speed queries; BITS default 4,5,6).
//!
//! With `PQ_PASS_KERNELS` set, instead: one thread's time (median of 15)
//! to score 150,000 of the store's codes by the hip turn's AVX2 scan and
//! their trained 16-byte codes by lookups, a code at a time and eight at a
//! time by AVX2 gathers (the byte 255 kept for a missing direction, so
//! the 256th centre is read as the 255th: a timing, not a ranking).
use glam::Vec3;
use posedb::advanced::Internals;
use posedb::align::direction_weights;
use posedb::db::PoseDb;
use posedb::descriptor::DIRECTIONS;
use posedb::index::cells::{CODE_BYTES, ChordQuery, best, decode_code, hip_turned};
use posedb::query::FAR_MAX_CANDIDATES;
use posedb::query::QueryPose;
use std::collections::HashSet;
use std::path::Path;

#[path = "common/far_truth.rs"]
mod far_truth;
use far_truth::{FarTruth, far_scan, far_truth};

/// The octahedral grid cell of a unit vector, `b` bits a coordinate.
fn grid_cell(v: Vec3, b: u32) -> (u32, u32) {
    let p = v / (v.x.abs() + v.y.abs() + v.z.abs());
    let (u, w) = if p.z >= 0.0 {
        (p.x, p.y)
    } else {
        (
            (1.0 - p.y.abs()) * p.x.signum(),
            (1.0 - p.x.abs()) * p.y.signum(),
        )
    };
    let top = ((1u32 << b) - 1) as f32;
    let q = |t: f32| ((t + 1.0) * 0.5 * top).round().clamp(0.0, top) as u32;
    (q(u), q(w))
}

/// The unit vector at a grid cell's centre.
fn grid_centre(i: u32, j: u32, b: u32) -> Vec3 {
    let top = ((1u32 << b) - 1) as f32;
    let (u, w) = (i as f32 / top * 2.0 - 1.0, j as f32 / top * 2.0 - 1.0);
    let z = 1.0 - u.abs() - w.abs();
    let (x, y) = if z >= 0.0 {
        (u, w)
    } else {
        ((1.0 - w.abs()) * u.signum(), (1.0 - u.abs()) * w.signum())
    };
    Vec3::new(x, y, z).normalize()
}

/// Each direction's grid cell (`u32::MAX` where missing).
fn grid_code(c: &[u8], b: u32) -> [u32; DIRECTIONS] {
    let d = decode_code(c);
    std::array::from_fn(|k| {
        if d[k] == Vec3::ZERO {
            u32::MAX
        } else {
            let (i, j) = grid_cell(d[k], b);
            i << b | j
        }
    })
}

/// The query's tables: `[direction][cell]` the weighted chord from its
/// hip-turned direction to each of `centres[direction]`.
fn chord_tables(
    q: &posedb::descriptor::Directions,
    w: &[f32; DIRECTIONS],
    centres: &[&[Vec3]],
) -> Vec<Vec<f32>> {
    let t = hip_turned(q);
    (0..DIRECTIONS)
        .map(|k| {
            centres[k]
                .iter()
                .map(|c| w[k] * (t[k] - *c).length())
                .collect()
        })
        .collect()
}

/// [`chord_tables`] for the grid of `b` bits a coordinate, the same for
/// every direction.
fn tables(q: &posedb::descriptor::Directions, w: &[f32; DIRECTIONS], b: u32) -> Vec<Vec<f32>> {
    let side = 1u32 << b;
    let grid: Vec<Vec3> = (0..side * side)
        .map(|c| grid_centre(c >> b, c & (side - 1), b))
        .collect();
    chord_tables(q, w, &[&grid[..]; DIRECTIONS])
}

/// Per direction, 256 centres trained by spherical k-means on the
/// directions of `sample` (hip-turned codes), and a table from each fine
/// octahedral cell (8 bits a coordinate) to its nearest centre, so that a
/// code is encoded by two roundings and a lookup.
struct Trained {
    centres: Vec<Vec<Vec3>>,
    lut: Vec<Vec<u8>>,
}

const FINE: u32 = 8;

impl Trained {
    fn new(sample: &[[Vec3; DIRECTIONS]]) -> Trained {
        let mut centres = Vec::new();
        let mut lut = Vec::new();
        for k in 0..DIRECTIONS {
            let pts: Vec<Vec3> = sample
                .iter()
                .map(|d| d[k])
                .filter(|v| *v != Vec3::ZERO)
                .collect();
            if pts.is_empty() {
                // A direction no sampled code has: never looked up.
                centres.push(vec![Vec3::X; 256]);
                lut.push(vec![0; 1 << (2 * FINE)]);
                continue;
            }
            let step = (pts.len() / 256).max(1);
            let mut c: Vec<Vec3> = (0..256).map(|i| pts[(i * step) % pts.len()]).collect();
            for _ in 0..10 {
                let mut sum = vec![Vec3::ZERO; 256];
                for p in &pts {
                    sum[nearest(&c, *p)] += *p;
                }
                for (ci, si) in c.iter_mut().zip(&sum) {
                    if *si != Vec3::ZERO {
                        *ci = si.normalize();
                    }
                }
            }
            let side = 1u32 << FINE;
            lut.push(
                (0..side * side)
                    .map(|f| nearest(&c, grid_centre(f >> FINE, f & (side - 1), FINE)) as u8)
                    .collect(),
            );
            centres.push(c);
        }
        Trained { centres, lut }
    }

    /// Each direction's centre (`u32::MAX` where missing): its fine grid
    /// cell looked up.
    fn code(&self, c: &[u8]) -> [u32; DIRECTIONS] {
        let fine = grid_code(c, FINE);
        std::array::from_fn(|k| match fine[k] {
            u32::MAX => u32::MAX,
            f => self.lut[k][f as usize] as u32,
        })
    }

    fn tables(&self, q: &posedb::descriptor::Directions, w: &[f32; DIRECTIONS]) -> Vec<Vec<f32>> {
        let centres: Vec<&[Vec3]> = self.centres.iter().map(|c| &c[..]).collect();
        chord_tables(q, w, &centres)
    }
}

fn nearest(c: &[Vec3], p: Vec3) -> usize {
    let mut best = (f32::NEG_INFINITY, 0);
    for (i, ci) in c.iter().enumerate() {
        let d = ci.dot(p);
        if d > best.0 {
            best = (d, i);
        }
    }
    best.1
}

/// The weighted mean chord by the tables, directions missing on either
/// side left out.
fn grid_score(t: &[Vec<f32>], w: &[f32; DIRECTIONS], code: &[u32; DIRECTIONS]) -> f32 {
    let (mut num, mut den) = (0.0f32, 0.0f32);
    for k in 0..DIRECTIONS {
        if code[k] != u32::MAX && w[k] > 0.0 {
            num += t[k][code[k] as usize];
            den += w[k];
        }
    }
    if den > 0.0 { num / den } else { f32::INFINITY }
}

/// The first frames of the every-turn ranking counted in brackets.
const FIRST: usize = 400;

/// The scan by lookups in its plainest form: a code's 16 bytes index 16
/// tables of 256 weighted chords and 16 of 256 weights (0 for the byte
/// 255, a missing direction), one weighted mean a code.
fn lookup_scan(
    num: &[[f32; 256]; DIRECTIONS],
    den: &[[f32; 256]; DIRECTIONS],
    codes: &[u8],
    out: &mut Vec<f32>,
) {
    const ONES: u128 = u128::MAX / 255;
    let full: f32 = den.iter().map(|t| t[0]).sum();
    for c in codes.chunks_exact(DIRECTIONS) {
        let c: &[u8; DIRECTIONS] = c.try_into().expect("16 bytes");
        // Four partial sums: one running sum is a chain of 16 dependent
        // additions.
        let mut n = [0.0f32; 4];
        for k in 0..DIRECTIONS {
            n[k % 4] += num[k][c[k] as usize];
        }
        let n = (n[0] + n[1]) + (n[2] + n[3]);
        // The weights counted: all of them unless a byte is 255 (a
        // missing direction, rare), found by a zero byte of !v.
        let v = !u128::from_le_bytes(*c);
        let d = if (v.wrapping_sub(ONES) & !v & (ONES << 7)) == 0 {
            full
        } else {
            (0..DIRECTIONS).map(|k| den[k][c[k] as usize]).sum()
        };
        out.push(if d > 0.0 { n / d } else { f32::INFINITY });
    }
}

/// [`lookup_scan`] eight codes at a time by AVX2 gathers, the codes laid
/// out by blocks of eight (`[direction][code]`, 128 bytes a block). The
/// weights counted are all of them less those of the bytes 255.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn gather_scan(
    num: &[[f32; 256]; DIRECTIONS],
    den: &[[f32; 256]; DIRECTIONS],
    blocks: &[u8],
    out: &mut Vec<f32>,
) {
    use std::arch::x86_64::*;
    let full: f32 = den.iter().map(|t| t[0]).sum();
    let flat: &[f32] = num.as_flattened();
    let none = _mm256_set1_epi32(255);
    for b in blocks.chunks_exact(8 * DIRECTIONS) {
        let mut acc = [_mm256_setzero_ps(); 4];
        let mut gone = _mm256_setzero_ps();
        for k in 0..DIRECTIONS {
            // SAFETY: 8 bytes of the block's 128; the gather reads table k's
            // 256 floats at byte indices.
            unsafe {
                let idx = _mm256_cvtepu8_epi32(_mm_loadl_epi64(b.as_ptr().add(8 * k).cast()));
                let v = _mm256_i32gather_ps::<4>(flat.as_ptr().add(256 * k), idx);
                acc[k % 4] = _mm256_add_ps(acc[k % 4], v);
                let miss = _mm256_castsi256_ps(_mm256_cmpeq_epi32(idx, none));
                gone = _mm256_add_ps(gone, _mm256_and_ps(miss, _mm256_set1_ps(den[k][0])));
            }
        }
        let n = _mm256_add_ps(_mm256_add_ps(acc[0], acc[1]), _mm256_add_ps(acc[2], acc[3]));
        let d = _mm256_sub_ps(_mm256_set1_ps(full), gone);
        let score = _mm256_div_ps(n, d);
        let score = _mm256_blendv_ps(
            _mm256_set1_ps(f32::INFINITY),
            score,
            _mm256_cmp_ps(d, _mm256_setzero_ps(), _CMP_GT_OQ),
        );
        let mut got = [0.0f32; 8];
        // SAFETY: `got` holds eight floats.
        unsafe { _mm256_storeu_ps(got.as_mut_ptr(), score) };
        out.extend_from_slice(&got);
    }
}

/// Medians of 15 runs (ms) of the hip turn's scan of 150,000 of the
/// store's 48-byte codes and of the lookup scans of as many 16-byte codes:
/// on one thread over the same codes; on two over codes further into the
/// store each run; the hip turn ten times over the same codes on one
/// thread and on two (whether two threads double a scan that reads only
/// cached codes); the gathers on one thread.
fn kernels(
    codes: &[u8],
    trained: &Trained,
    q: &posedb::descriptor::Directions,
    w: &[f32; DIRECTIONS],
) {
    let m = 150_000.min(codes.len() / CODE_BYTES);
    let long = &codes[..m * CODE_BYTES];
    // Every code of the store as 16 bytes, 255 for a missing direction.
    let all_short: Vec<u8> = codes
        .chunks_exact(CODE_BYTES)
        .flat_map(|c| {
            trained
                .code(c)
                .map(|x| if x == u32::MAX { 255 } else { x.min(254) as u8 })
        })
        .collect();
    let short = &all_short[..m * DIRECTIONS];
    let t = trained.tables(q, w);
    let mut num = [[0.0f32; 256]; DIRECTIONS];
    let mut den = [[0.0f32; 256]; DIRECTIONS];
    for k in 0..DIRECTIONS {
        for c in 0..255 {
            num[k][c] = t[k][c];
            den[k][c] = w[k];
        }
    }
    let blocks: Vec<u8> = short
        .chunks_exact(8 * DIRECTIONS)
        .flat_map(|b| (0..DIRECTIONS).flat_map(move |k| (0..8).map(move |i| b[i * DIRECTIONS + k])))
        .collect();
    let cq = ChordQuery::new(q, w);
    let median = |f: &mut dyn FnMut() -> f32| {
        let mut times: Vec<f64> = (0..15)
            .map(|_| {
                let t = std::time::Instant::now();
                std::hint::black_box(f());
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        times.sort_by(f64::total_cmp);
        times[7]
    };
    let mut out = Vec::with_capacity(m);
    let hip = median(&mut || {
        out.clear();
        cq.score_run_at_hip(long, &mut out);
        out[m / 2]
    });
    let look = median(&mut || {
        out.clear();
        lookup_scan(&num, &den, short, &mut out);
        out[m / 2]
    });
    println!(
        "{m} codes, one thread, median of 15: the hip turn's scan {hip:.3} ms, the lookup scan {look:.3} ms"
    );
    // Both threads, each half of 150,000 codes from a place that moves by
    // 150,000 from run to run over the whole store (48 bytes a code: more
    // than the L3 from 700,000 codes on), as queries read cells all over.
    let total = codes.len() / CODE_BYTES;
    let windows = (total / m).max(1);
    // Median of 15 runs on two threads, each scoring half of `m` codes
    // from `at(run)` on.
    let two_threads = |at: &dyn Fn(usize) -> usize, f: &(dyn Fn(usize, usize) -> f32 + Sync)| {
        let mut times: Vec<f64> = (0..15)
            .map(|r| {
                let at = at(r);
                let t = std::time::Instant::now();
                let (a, b) = rayon::join(|| f(at, m / 2), || f(at + m / 2, m - m / 2));
                std::hint::black_box(a + b);
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        times.sort_by(f64::total_cmp);
        times[7]
    };
    let moving = |r: usize| (r % windows) * m;
    let hip2 = two_threads(&moving, &|at, len| {
        let mut o = Vec::with_capacity(len);
        cq.score_run_at_hip(&codes[at * CODE_BYTES..(at + len) * CODE_BYTES], &mut o);
        o[len / 2]
    });
    let look2 = two_threads(&moving, &|at, len| {
        let mut o = Vec::with_capacity(len);
        lookup_scan(
            &num,
            &den,
            &all_short[at * DIRECTIONS..(at + len) * DIRECTIONS],
            &mut o,
        );
        o[len / 2]
    });
    println!(
        "{m} codes, two threads, each run {m} codes further into the store's {total}, median of 15: the hip turn's scan {hip2:.3} ms, the lookup scan {look2:.3} ms"
    );
    let hip3 = two_threads(&|_| 0, &|at, len| {
        let mut o = Vec::with_capacity(len);
        for _ in 0..10 {
            o.clear();
            cq.score_run_at_hip(&codes[at * CODE_BYTES..(at + len) * CODE_BYTES], &mut o);
        }
        o[len / 2]
    });
    let hip1 = median(&mut || {
        for _ in 0..10 {
            out.clear();
            cq.score_run_at_hip(long, &mut out);
        }
        out[m / 2]
    });
    println!(
        "the same {m} codes ten times a run (cached), median of 15: the hip turn's scan on one thread {hip1:.3} ms, on two {hip3:.3} ms"
    );
    let missing = blocks
        .chunks_exact(8 * DIRECTIONS)
        .filter(|b| b.contains(&255))
        .count();
    println!(
        "{missing} of {} blocks with a missing direction",
        blocks.len() / (8 * DIRECTIONS)
    );
    #[cfg(target_arch = "x86_64")]
    if is_x86_feature_detected!("avx2") {
        let (mut check, mut gathered) = (Vec::new(), Vec::new());
        lookup_scan(&num, &den, &short[..blocks.len()], &mut check);
        // SAFETY: the CPU has AVX2 (checked above).
        unsafe { gather_scan(&num, &den, &blocks, &mut gathered) };
        let off = check
            .iter()
            .zip(&gathered)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(off < 1e-5, "the gathers against the plain lookups: {off}");
        let gather = median(&mut || {
            out.clear();
            // SAFETY: as above.
            unsafe { gather_scan(&num, &den, &blocks, &mut out) };
            out[m / 2]
        });
        println!("eight codes at a time by AVX2 gathers: {gather:.3} ms");
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let store = args.get(1).expect("STORE.redb");
    let n: usize = args.get(2).map_or(40, |s| s.parse().expect("QUERIES"));
    let seed: u64 = args.get(3).map_or(7, |s| s.parse().expect("SEED"));
    let bits: Vec<u32> = args.get(4).map_or(vec![4, 5, 6], |s| {
        s.split(',').map(|b| b.parse().expect("BITS")).collect()
    });
    let db = PoseDb::open_read_only(Path::new(store)).expect("store");
    let snap = db.snapshot().expect("snapshot");
    let index = db.index_for(&snap).expect("index");
    let w = direction_weights(&Default::default());
    let (srcs, _) = posedb::eval::sources(Path::new("../shared/data/bvh"));
    let queries = posedb::eval::speed_queries(&srcs, 2 * n, seed ^ posedb::eval::SPEED_SEED);
    let scan = far_scan(index.as_ref());
    let asked = FAR_MAX_CANDIDATES;
    let takes = [asked, 2 * asked, 4 * asked, 8 * asked];
    let (mut truths, mut tops) = (0usize, 0usize);
    // [pass][take]: pass 0 the hip turn, then one per B, then the trained
    // centres.
    let mut truth_kept = vec![[0usize; 4]; 2 + bits.len()];
    let mut top_kept = vec![[0usize; 4]; 2 + bits.len()];
    let codes = index.codes();
    let every = (index.len() / 50_000).max(1);
    let sample: Vec<[Vec3; DIRECTIONS]> = (0..index.len())
        .step_by(every)
        .map(|it| decode_code(&codes[it * CODE_BYTES..][..CODE_BYTES]))
        .collect();
    let trained = Trained::new(&sample);
    if std::env::var_os("PQ_PASS_KERNELS").is_some() {
        let q = decode_code(&codes[..CODE_BYTES]);
        kernels(codes, &trained, &q, &w);
        return;
    }
    for sq in queries.iter().filter(|q| q.held_out).take(n) {
        let pose = QueryPose::of_frame(sq.clip, sq.frame);
        let d = pose.directions();
        let FarTruth {
            all,
            truth,
            top: top400,
        } = far_truth(&snap, index.as_ref(), &pose, scan, asked, FIRST);
        let q = ChordQuery::new(d, &w);
        let code = |it: u32| &codes[it as usize * CODE_BYTES..][..CODE_BYTES];
        let mut passes: Vec<Vec<(f32, u32)>> = vec![
            all.iter()
                .map(|&(_, it)| (q.score_at_hip(code(it)), it))
                .collect(),
        ];
        // The query's weights, zero where it has no direction (as ChordQuery's).
        let mut wq = w;
        for (k, v) in d.iter().enumerate() {
            if *v == Vec3::ZERO {
                wq[k] = 0.0;
            }
        }
        for &b in &bits {
            let t = tables(d, &wq, b);
            passes.push(
                all.iter()
                    .map(|&(_, it)| (grid_score(&t, &wq, &grid_code(code(it), b)), it))
                    .collect(),
            );
        }
        let t = trained.tables(d, &wq);
        passes.push(
            all.iter()
                .map(|&(_, it)| (grid_score(&t, &wq, &trained.code(code(it))), it))
                .collect(),
        );
        for (p, scored) in passes.into_iter().enumerate() {
            let ranked = best(scored, *takes.last().expect("takes"));
            for (j, &m) in takes.iter().enumerate() {
                let kept: HashSet<u32> = ranked.iter().take(m).map(|x| x.1).collect();
                truth_kept[p][j] += truth.iter().filter(|it| kept.contains(it)).count();
                top_kept[p][j] += top400.iter().filter(|it| kept.contains(it)).count();
            }
        }
        truths += truth.len();
        tops += top400.len();
    }
    println!(
        "{} frames, {n} queries of skeletons not in the store (seed {seed}), {scan} frames scanned each",
        index.len()
    );
    for (p, name) in std::iter::once("the hip turn, 48-byte codes".to_string())
        .chain(bits.iter().map(|b| {
            format!(
                "the grid, {b} bits a coordinate ({} bytes a code)",
                (2 * b * DIRECTIONS as u32).div_ceil(8)
            )
        }))
        .chain(std::iter::once(
            "256 trained centres a direction (16 bytes a code)".to_string(),
        ))
        .enumerate()
    {
        let held: Vec<String> = takes
            .iter()
            .enumerate()
            .map(|(j, m)| {
                format!(
                    "{m}: {}/{truths} ({}/{tops})",
                    truth_kept[p][j], top_kept[p][j]
                )
            })
            .collect();
        println!("{name}: {}", held.join(", "));
    }
}
