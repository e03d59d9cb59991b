//! Test helpers shared by the host steps' tests: host results against candle's, and random data.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// `n` values drawn uniformly from [−2, 2).
pub(crate) fn uniform(n: usize, rng: &mut ChaCha8Rng) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-2.0f32..2.0)).collect()
}

pub(crate) fn bits_equal(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Each host gradient in `got` against candle's gradient of the matching parameter in `store`.
pub(crate) fn assert_grads_close<'a>(
    vars: impl IntoIterator<Item = candle_core::Var>,
    got: impl Iterator<Item = &'a [f32]>,
    store: &candle_core::backprop::GradStore,
    what: &str,
) {
    let mut n = 0;
    for (var, got) in vars.into_iter().zip(got) {
        let want = store
            .get(var.as_tensor())
            .expect("candle has a gradient for it");
        assert_close(got, &want.flatten_all().unwrap().to_vec1().unwrap(), what);
        n += 1;
    }
    assert!(n > 0, "{what}: no gradients compared");
}

/// |got − want| ≤ 1e-4 · (1 + max |want|) element by element (f32 products of up to 256 terms summed in
/// another order).
pub(crate) fn assert_close(got: &[f32], want: &[f32], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    let scale = 1.0 + want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    for (i, (a, b)) in got.iter().zip(want).enumerate() {
        assert!(
            (a - b).abs() <= 1e-4 * scale,
            "{what}[{i}]: host {a} vs candle {b} (scale {scale})"
        );
    }
}
