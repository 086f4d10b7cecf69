//! The scene's only randomness: the latent noise z ~ N(0, I) each model
//! agent draws each step. It is a pure function of (seed, agent id, step),
//! so runs repeat bit for bit whatever agents come and go, in whatever
//! order, on whatever thread.

fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// Uniform in (0, 1], never 0 (Box-Muller takes its logarithm).
fn uniform(key: u64) -> f64 {
    ((splitmix64(key) >> 11) as f64 + 1.0) * (1.0 / (1u64 << 53) as f64)
}

/// Fills `out` with standard normal samples for one agent at one step.
pub fn latent_noise(seed: u64, agent_id: u64, step: u64, out: &mut [f32]) {
    let base = splitmix64(seed ^ splitmix64(agent_id ^ splitmix64(step)));
    for (k, pair) in out.chunks_mut(2).enumerate() {
        let u1 = uniform(base.wrapping_add(2 * k as u64));
        let u2 = uniform(base.wrapping_add(2 * k as u64 + 1));
        let r = (-2.0 * u1.ln()).sqrt();
        let a = std::f64::consts::TAU * u2;
        pair[0] = (r * a.cos()) as f32;
        if pair.len() > 1 {
            pair[1] = (r * a.sin()) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeatable_and_distinct() {
        let mut a = [0.0f32; 5];
        let mut b = [0.0f32; 5];
        latent_noise(1, 2, 3, &mut a);
        latent_noise(1, 2, 3, &mut b);
        assert_eq!(a, b);
        latent_noise(1, 2, 4, &mut b);
        assert_ne!(a, b);
        latent_noise(2, 2, 3, &mut b);
        assert_ne!(a, b);
    }

    #[test]
    fn roughly_standard_normal() {
        let mut all = Vec::new();
        for step in 0..4000 {
            let mut z = [0.0f32; 4];
            latent_noise(9, 1, step, &mut z);
            all.extend_from_slice(&z);
        }
        let n = all.len() as f64;
        let mean = all.iter().map(|v| *v as f64).sum::<f64>() / n;
        let var = all.iter().map(|v| (*v as f64 - mean).powi(2)).sum::<f64>() / n;
        assert!(mean.abs() < 0.03, "{mean}");
        assert!((var - 1.0).abs() < 0.05, "{var}");
    }
}
