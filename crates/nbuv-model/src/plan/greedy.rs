//! Greedy NBUV: at a camera position, the light state with the largest
//! predicted information gain, by exhaustive (rayon-parallel) search.

use rayon::prelude::*;

use crate::estimate::information_gain;
use crate::geometry::SpotLight;
use crate::plan::model::ScanModel;
use crate::plan::predict::{
    predict_faces, predict_faces_sharing, shared_light_map, CameraGeometry, FacePrediction,
    PredictorSettings,
};

/// The outcome of one greedy decision.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    /// Index of the chosen candidate.
    pub index: usize,
    /// Its predicted gain, nats.
    pub gain: f64,
    /// Predicted gain of every candidate, nats.
    pub gains: Vec<f64>,
}

/// Predicted gain of a sparse quality list against the current `q_ml`.
pub fn sparse_gain(lambda: &[f64], q_ml: &[f64], q: &[(u32, f64)]) -> f64 {
    q.iter()
        .map(|&(f, v)| {
            let f = f as usize;
            information_gain(&lambda[f..=f], &q_ml[f..=f], &[v])
        })
        .sum()
}

/// Like [`choose_light`], but each candidate's score is its predicted gain
/// minus `penalty_nats_per_m` times the distance its light carriage travels
/// from `previous_light_m` (beyond the paper: a travel-length penalty).
/// `Choice::gain` and `Choice::gains` stay the unpenalised gains.
pub fn choose_light_penalised(
    model: &ScanModel,
    geom: &CameraGeometry,
    candidates: &[SpotLight],
    q_ml: &[f64],
    settings: &PredictorSettings,
    previous_light_m: crate::math::Vec3,
    penalty_nats_per_m: f64,
) -> Option<Choice> {
    let plain = choose_light(model, geom, candidates, q_ml, settings)?;
    if penalty_nats_per_m <= 0.0 {
        return Some(plain);
    }
    let score = |i: usize| {
        plain.gains[i] - penalty_nats_per_m * (candidates[i].position - previous_light_m).norm()
    };
    let index = (0..candidates.len()).max_by(|&a, &b| score(a).total_cmp(&score(b)))?;
    Some(Choice {
        index,
        gain: plain.gains[index],
        gains: plain.gains,
    })
}

/// The best of `candidates` seen from `geom` (the camera's geometry pass,
/// computed once for all candidates), given the current fused quality
/// `q_ml` (prior included). `None` if there are no candidates.
pub fn choose_light(
    model: &ScanModel,
    geom: &CameraGeometry,
    candidates: &[SpotLight],
    q_ml: &[f64],
    settings: &PredictorSettings,
) -> Option<Choice> {
    // Candidates at one position (the paper's 9 orientations) share one
    // light distance map wide enough for all their cones.
    let mut groups: Vec<(crate::math::Vec3, Vec<usize>)> = Vec::new();
    for (i, l) in candidates.iter().enumerate() {
        match groups.iter_mut().find(|g| g.0 == l.position) {
            Some(g) => g.1.push(i),
            None => groups.push((l.position, vec![i])),
        }
    }
    let mut gains = vec![0.0; candidates.len()];
    let per_group: Vec<Vec<(usize, f64)>> = groups
        .par_iter()
        .map(|(pos, members)| {
            let reach = members
                .iter()
                .map(|&i| {
                    let l = &candidates[i];
                    (-l.direction.z).clamp(-1.0, 1.0).acos() + l.half_angle_rad
                })
                .fold(0.0, f64::max);
            let narrowest = members
                .iter()
                .map(|&i| candidates[i].half_angle_rad)
                .fold(f64::INFINITY, f64::min);
            let shared = (members.len() > 1 && reach * 1.01 < SpotLight::MAX_HALF_ANGLE_RAD)
                .then(|| shared_light_map(model, *pos, reach * 1.01, narrowest, settings));
            let gain = |faces: &[FacePrediction]| {
                let q: Vec<(u32, f64)> = faces.iter().map(|f| (f.face, f.q)).collect();
                sparse_gain(&model.lambda, q_ml, &q)
            };
            match &shared {
                // one shadow test per sample for all orientations
                Some(map) => {
                    let lights: Vec<SpotLight> = members.iter().map(|&i| candidates[i]).collect();
                    predict_faces_sharing(model, geom, &lights, settings, map)
                        .iter()
                        .zip(members)
                        .map(|(faces, &i)| (i, gain(faces)))
                        .collect()
                }
                None => members
                    .par_iter()
                    .map(|&i| {
                        (
                            i,
                            gain(&predict_faces(model, geom, &candidates[i], settings)),
                        )
                    })
                    .collect(),
            }
        })
        .collect();
    for (i, g) in per_group.into_iter().flatten() {
        gains[i] = g;
    }
    let (index, gain) =
        gains
            .iter()
            .copied()
            .enumerate()
            .fold(None, |best: Option<(usize, f64)>, (i, g)| match best {
                Some((_, bg)) if bg >= g => best,
                _ => Some((i, g)),
            })?;
    Some(Choice { index, gain, gains })
}

/// One-step lookahead (beyond the paper): of the `top_k` candidates with
/// the largest immediate gain at this camera position, the one whose gain
/// plus the best gain at the next camera position (`next`: its geometry and
/// candidates), after fusing this view's predicted quality, is largest.
/// `Choice::gain` is the chosen candidate's immediate gain; `Choice::gains`
/// the immediate gains of all. Without `next` (the last view) or with
/// `top_k <= 1` it is [`choose_light`].
pub fn choose_light_lookahead(
    model: &ScanModel,
    geom: &CameraGeometry,
    candidates: &[SpotLight],
    q_ml: &[f64],
    settings: &PredictorSettings,
    next: Option<(&CameraGeometry, &[SpotLight])>,
    top_k: usize,
) -> Option<Choice> {
    let plain = choose_light(model, geom, candidates, q_ml, settings)?;
    let Some((next_geom, next_candidates)) = next else {
        return Some(plain);
    };
    if top_k <= 1 || next_candidates.is_empty() {
        return Some(plain);
    }
    let mut order: Vec<usize> = (0..candidates.len()).collect();
    order.sort_by(|&a, &b| plain.gains[b].total_cmp(&plain.gains[a]));
    order.truncate(top_k);
    let scored: Vec<(usize, f64)> = order
        .iter()
        .map(|&i| {
            let q = predict_faces(model, geom, &candidates[i], settings);
            let mut q_next = q_ml.to_vec();
            for f in &q {
                q_next[f.face as usize] += f.q;
            }
            let best_next = choose_light(model, next_geom, next_candidates, &q_next, settings)
                .map_or(0.0, |c| c.gain);
            (i, plain.gains[i] + best_next)
        })
        .collect();
    let (index, _) = scored.into_iter().max_by(|a, b| a.1.total_cmp(&b.1))?;
    Some(Choice {
        index,
        gain: plain.gains[index],
        gains: plain.gains,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::Q_PRIOR;
    use crate::geometry::{Albedo, Bvh, Intrinsics, Surface};
    use crate::math::Vec3;
    use crate::plan::model::View;
    use crate::plan::predict::predict_quality;

    // long: one test scenario: three candidate lights, the best gain, the travel penalty, the lookahead, each against an independent sum
    #[test]
    fn greedy_picks_the_best_gain_and_the_penalty_trades_it_for_travel() {
        let mesh = crate::scenes::plane(Vec3::ZERO, 0.5, 0.5, 25, 25);
        let surface = Surface::new(mesh, Albedo::Uniform(0.5));
        let bvh = Bvh::new(&surface.mesh);
        let k = Intrinsics::from_hfov(64, 48, 60f64.to_radians());
        let model = ScanModel::for_tests(&surface, &bvh, k);
        let c = Vec3::new(0.0, 0.0, 0.3);
        let t = crate::plan::LightTemplate {
            half_angle_rad: 30f64.to_radians(),
            c0: 20_000.0,
        };
        // 1 cm baseline (backscatter), 8 cm, and one aimed away from the view
        let lights = [
            t.at(c + Vec3::new(0.01, 0.0, 0.0), -Vec3::Z),
            t.at(c + Vec3::new(0.08, 0.0, 0.0), -Vec3::Z),
            t.at(c + Vec3::new(0.08, 0.0, 0.0), Vec3::new(1.0, 0.0, -0.2)),
        ];
        let cam = View {
            camera_position_m: c,
            camera_forward: -Vec3::Z,
            camera_up: Vec3::Y,
            light: lights[0],
        }
        .camera(k);
        let s = PredictorSettings::default();
        let geom = CameraGeometry::compute(&model, &cam, &s);
        let q = vec![Q_PRIOR; model.faces()];
        let best = choose_light(&model, &geom, &lights, &q, &s).unwrap();
        // the gains are the independent sums over the predicted faces
        for (i, l) in lights.iter().enumerate() {
            let g = sparse_gain(&model.lambda, &q, &predict_quality(&model, &geom, l, &s));
            // lights 1 and 2 share a position, hence one wider light map
            assert!(
                (g - best.gains[i]).abs() <= 1e-2 * g.abs(),
                "{g} vs {}",
                best.gains[i]
            );
        }
        assert_eq!(best.index, 1, "gains {:?}", best.gains);
        assert!(best.gains[2] < best.gains[1]);
        // a heavy travel penalty keeps the light near where it was
        let stay = choose_light_penalised(&model, &geom, &lights, &q, &s, lights[0].position, 1e9)
            .unwrap();
        assert_eq!(stay.index, 0);
        assert_eq!(stay.gains, best.gains);
        let free = choose_light_penalised(&model, &geom, &lights, &q, &s, lights[0].position, 0.0)
            .unwrap();
        assert_eq!(free.index, 1);
        assert!(choose_light(&model, &geom, &[], &q, &s).is_none());
        // lookahead without a next view is greedy; with one it picks among
        // the top candidates the one with the best two-view total, which is
        // checked against an independent two-view sum
        let no_next = choose_light_lookahead(&model, &geom, &lights, &q, &s, None, 3).unwrap();
        assert_eq!(no_next.index, best.index);
        let c2 = Vec3::new(0.05, 0.0, 0.3);
        let cam2 = View {
            camera_position_m: c2,
            camera_forward: -Vec3::Z,
            camera_up: Vec3::Y,
            light: lights[0],
        }
        .camera(k);
        let geom2 = CameraGeometry::compute(&model, &cam2, &s);
        let next_lights = [t.at(c2 + Vec3::new(0.08, 0.0, 0.0), -Vec3::Z)];
        let la = choose_light_lookahead(
            &model,
            &geom,
            &lights,
            &q,
            &s,
            Some((&geom2, &next_lights)),
            3,
        )
        .unwrap();
        let total = |i: usize| {
            let p = predict_quality(&model, &geom, &lights[i], &s);
            let mut q1 = q.clone();
            for &(f, v) in &p {
                q1[f as usize] += v;
            }
            let p2 = predict_quality(&model, &geom2, &next_lights[0], &s);
            best.gains[i] + sparse_gain(&model.lambda, &q1, &p2)
        };
        let best_total = (0..3).map(total).fold(f64::MIN, f64::max);
        assert!((total(la.index) - best_total).abs() <= 1e-6 * best_total);
    }
}
