//! The optimiser step and the finiteness check that follows it, on a model
//! the size of a fit's densification phase (20,000 Gaussians, SH degree 3,
//! 16 screws, 5 configurations).

use criterion::{Criterion, criterion_group, criterion_main};
use screwsplat_model::Model;
use screwsplat_train::adam::ModelOptimizer;
use screwsplat_train::fit::first_non_finite_parameter;
use screwsplat_train::grads::Grads;
use screwsplat_train::schedule::{Frozen, LearningRates};
use std::hint::black_box;

fn setup() -> (Model, ModelOptimizer, Grads) {
    let model = Model::init(20_000, 0.3, 8, 8, 5, 16, 1);
    let optimizer = ModelOptimizer::new(&model, LearningRates::default());
    let mut grads = Grads::zeros(&model);
    let wave = |i: usize| ((i * 37 % 101) as f32 - 50.0) * 1e-4;
    for (i, v) in grads.sh.iter_mut().enumerate() {
        *v = wave(i);
    }
    for (i, v) in grads.part_logits.iter_mut().enumerate() {
        *v = wave(i + 7);
    }
    for (i, v) in grads.means.as_flattened_mut().iter_mut().enumerate() {
        *v = wave(i + 3);
    }
    (model, optimizer, grads)
}

fn bench(c: &mut Criterion) {
    let (mut model, mut optimizer, grads) = setup();
    let frozen = Frozen {
        screws: false,
        angles: false,
        gamma: false,
        part_logits: false,
    };
    let mut step = 0;
    c.bench_function("adam_step_20k_sh3_16_screws", |b| {
        b.iter(|| {
            step += 1;
            optimizer.step_scaled(&mut model, &grads, step, &frozen, 1.0);
        })
    });
    // Moments left to decay with no gradient for 850 steps, as those of
    // Gaussians no view reaches: the first moments are subnormal by then.
    let (mut decayed, mut decayed_optimizer, grads) = setup();
    decayed_optimizer.step_scaled(&mut decayed, &grads, 1, &frozen, 1.0);
    let zero = Grads::zeros(&decayed);
    for t in 2..=850 {
        decayed_optimizer.step_scaled(&mut decayed, &zero, t, &frozen, 1.0);
    }
    let mut t = 850;
    c.bench_function("adam_step_20k_sh3_16_screws_subnormal_moments", |b| {
        b.iter(|| {
            t += 1;
            decayed_optimizer.step_scaled(&mut decayed, &zero, t, &frozen, 1.0);
        })
    });
    c.bench_function("non_finite_check_20k_sh3_16_screws", |b| {
        b.iter(|| black_box(first_non_finite_parameter(black_box(&model))))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
