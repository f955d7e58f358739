//! What a distance means: the share of a reference set of unrelated pose
//! pairs that are farther apart. A similarity of 0.99 reads "closer than
//! 99% of random pose pairs".
//!
//! The reference set is pairs of frames of two different clips of
//! `shared/data/bvh` (every rig of the working set, each clip weighted
//! equally), scored with the default weights; its quantiles below are
//! regenerated with `cargo run --release --example similarity_table --
//! ../shared/data/bvh` whenever the descriptor changes, and versioned with
//! it ([`super::DESCRIPTOR_VERSION`]). Between two quantiles the share is
//! interpolated linearly in the distance; below the first it falls
//! linearly to 1 at distance 0, above the last it is 0.

use super::Form;

/// Cumulative shares the tables give distances for.
pub const SHARES: [f32; N] = [
    0.00001, 0.00002, 0.00005, 0.0001, 0.0002, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.03, 0.05,
    0.07, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.98, 0.99, 1.0,
];

/// Entries per table.
pub const N: usize = 28;

/// `DIRECTIONS_TABLE[i]`: the distance below which `SHARES[i]` of the
/// reference pairs lie, for [`Form::Directions`].
pub const DIRECTIONS_TABLE: [f32; N] = [
    0.0374, 0.0461, 0.0590, 0.0690, 0.0826, 0.1068, 0.1249, 0.1450, 0.1738, 0.1982, 0.2263, 0.2456,
    0.2737, 0.2950, 0.3209, 0.3550, 0.3826, 0.4285, 0.4694, 0.5083, 0.5481, 0.5912, 0.6420, 0.7123,
    0.7716, 0.8461, 0.9047, 1.6796,
];

/// As [`DIRECTIONS_TABLE`], for [`Form::Positions`].
pub const POSITIONS_TABLE: [f32; N] = [
    0.0077, 0.0091, 0.0116, 0.0140, 0.0173, 0.0237, 0.0289, 0.0344, 0.0420, 0.0485, 0.0561, 0.0612,
    0.0683, 0.0736, 0.0800, 0.0886, 0.0958, 0.1083, 0.1194, 0.1301, 0.1414, 0.1541, 0.1700, 0.1938,
    0.2136, 0.2367, 0.2547, 0.7335,
];

/// As [`DIRECTIONS_TABLE`], for [`Form::Joints`].
pub const JOINTS_TABLE: [f32; N] = [
    0.0068, 0.0087, 0.0109, 0.0130, 0.0161, 0.0222, 0.0279, 0.0352, 0.0453, 0.0545, 0.0657, 0.0732,
    0.0834, 0.0904, 0.0991, 0.1104, 0.1195, 0.1344, 0.1473, 0.1598, 0.1726, 0.1872, 0.2054, 0.2331,
    0.2602, 0.2961, 0.3227, 0.7421,
];

/// The quantile table of a form.
pub fn table(form: Form) -> &'static [f32; N] {
    match form {
        Form::Directions => &DIRECTIONS_TABLE,
        Form::Positions => &POSITIONS_TABLE,
        Form::Joints => &JOINTS_TABLE,
    }
}

/// The share of reference pairs closer than `d` under a table.
pub fn share_closer(table: &[f32; N], d: f32) -> f32 {
    // (NaN and non-positive distances alike.)
    if d.is_nan() || d <= 0.0 {
        return 0.0;
    }
    if d <= table[0] {
        return SHARES[0] * d / table[0];
    }
    for i in 1..SHARES.len() {
        if d <= table[i] {
            let span = table[i] - table[i - 1];
            let t = if span > 0.0 {
                (d - table[i - 1]) / span
            } else {
                1.0
            };
            return SHARES[i - 1] + t * (SHARES[i] - SHARES[i - 1]);
        }
    }
    1.0
}

/// Similarity of a distance of the default descriptor.
pub fn similarity(d: f32) -> f32 {
    similarity_of(Form::Directions, d)
}

/// Similarity of a distance of a form: `1 - share_closer`.
pub fn similarity_of(form: Form, d: f32) -> f32 {
    1.0 - share_closer(table(form), d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn similarity_falls_from_one_to_zero_through_the_table() {
        for form in Form::ALL {
            let t = table(form);
            assert!(t.windows(2).all(|w| w[0] <= w[1]), "{form:?} not sorted");
            assert_eq!(similarity_of(form, 0.0), 1.0);
            let at = |share: f32| t[SHARES.iter().position(|&x| x == share).expect("a share")];
            assert!((similarity_of(form, at(0.5)) - 0.5).abs() < 1e-6);
            assert!((similarity_of(form, at(0.99)) - 0.01).abs() < 1e-6);
            assert_eq!(similarity_of(form, t[N - 1] * 2.0), 0.0);
            let mut last = 1.0;
            for k in 0..200 {
                let s = similarity_of(form, k as f32 * 0.005);
                assert!(s <= last + 1e-7);
                last = s;
            }
        }
    }
}
