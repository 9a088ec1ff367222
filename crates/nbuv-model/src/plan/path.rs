//! Path optimisation: the whole sequence of camera + light states chosen
//! together by a generating-set (pattern) search with bounds (paper,
//! "Path Planning"; Kolda et al. 2006), started from the trivial path.
//!
//! Each view has 10 degrees of freedom: camera position (3) and tilt about
//! world x and y (2; no rotation about z, as in the paper), light position
//! (3) and tilt (2). Variables are scaled to [0, 1] over their bounds. The
//! search polls the 2N coordinate directions `+-Delta e_i` in a shuffled
//! order, in parallel batches, and moves to the best improving point of the
//! first batch that improves (opportunistic polling); after a poll without
//! improvement `Delta` halves. The objective is the predicted information
//! gain of the whole path, `sum_k lambda_k 0.5 ln(Q_k^ML(end) /
//! Q_k^ML(start))`, with per-view predicted qualities cached so a poll
//! re-predicts only the view it changes.

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::clearance::{ClearanceModel, DeviceState, RigState, Timing};
use crate::math::{Mat3, Vec3};
use crate::plan::candidates::{LightTemplate, TravelEnvelope};
use crate::plan::model::{ScanModel, View};
use crate::plan::predict::{densify, predict_view, PredictorSettings};

/// Degrees of freedom per view.
pub const DOF_PER_VIEW: usize = 10;

/// Settings of the pattern search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSearchSettings {
    /// Iterations (polls), the paper's 20.
    pub iterations: usize,
    /// Initial mesh size on the unit-scaled variables.
    pub initial_step: f64,
    /// Stop when the mesh size falls below this.
    pub min_step: f64,
    /// Poll points evaluated in parallel per batch.
    pub batch: usize,
    /// Seed of the poll order.
    pub seed: u64,
    /// Half-width of the horizontal position bounds around the trivial
    /// path, m.
    pub position_halfwidth_m: f64,
    /// Altitude bounds as fractions of the trivial altitude.
    pub altitude_range: (f64, f64),
    /// Largest camera tilt off nadir about each axis, radians.
    pub max_camera_tilt_rad: f64,
    /// Largest light tilt off nadir about each axis, radians.
    pub max_light_tilt_rad: f64,
}

impl PathSearchSettings {
    /// Defaults for a path flown at `altitude_m`.
    pub fn for_altitude(altitude_m: f64) -> Self {
        PathSearchSettings {
            iterations: 20,
            initial_step: 0.25,
            min_step: 1e-3,
            batch: 8,
            seed: 1,
            position_halfwidth_m: 0.5 * altitude_m,
            altitude_range: (0.6, 1.2),
            max_camera_tilt_rad: 30f64.to_radians(),
            max_light_tilt_rad: 45f64.to_radians(),
        }
    }
}

/// A unit direction from tilts about world x then world y, applied to
/// straight down: `(-cos tx sin ty, sin tx, -cos tx cos ty)`.
pub fn direction_from_tilts(tx_rad: f64, ty_rad: f64) -> Vec3 {
    let d = Mat3::rotation(Vec3::X, tx_rad).mul_vec(-Vec3::Z);
    Mat3::rotation(Vec3::Y, ty_rad).mul_vec(d).normalized()
}

/// The tilts of a unit direction pointing downward (inverse of
/// [`direction_from_tilts`]).
pub fn tilts_from_direction(d: Vec3) -> (f64, f64) {
    let d = d.normalized();
    let tx = d.y.clamp(-1.0, 1.0).asin();
    let ty = (-d.x).atan2(-d.z);
    (tx, ty)
}

/// A polled point: gain, changed view, scaled variables, the view and its
/// predicted qualities.
type Trial = (f64, usize, Vec<f64>, View, Vec<f64>);

/// Bounds of one variable.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bound {
    lo: f64,
    hi: f64,
}

/// The result of a path search.
#[derive(Debug, Clone)]
pub struct PathResult {
    /// The optimised views.
    pub views: Vec<View>,
    /// Predicted gain of the trivial path, nats.
    pub initial_gain: f64,
    /// Predicted gain of the optimised path, nats.
    pub gain: f64,
    /// Objective evaluations spent (view predictions).
    pub evaluations: usize,
    /// Iterations run.
    pub iterations: usize,
}

fn to_vars(v: &View) -> [f64; DOF_PER_VIEW] {
    let (ctx, cty) = tilts_from_direction(v.camera_forward);
    let (ltx, lty) = tilts_from_direction(v.light.direction);
    let c = v.camera_position_m;
    let l = v.light.position;
    [c.x, c.y, c.z, ctx, cty, l.x, l.y, l.z, ltx, lty]
}

fn from_vars(x: &[f64], template: LightTemplate) -> View {
    View {
        camera_position_m: Vec3::new(x[0], x[1], x[2]),
        camera_forward: direction_from_tilts(x[3], x[4]),
        camera_up: Vec3::Y,
        light: template.at(
            Vec3::new(x[5], x[6], x[7]),
            direction_from_tilts(x[8], x[9]),
        ),
    }
}

/// The rig's pose of a view (for the clearance checks).
pub fn rig_state(v: &View) -> RigState {
    RigState {
        camera: DeviceState {
            position_m: v.camera_position_m,
            direction: v.camera_forward,
        },
        light: DeviceState {
            position_m: v.light.position,
            direction: v.light.direction,
        },
    }
}

// long: the pattern search: bounds and scaling, then the poll loop over shuffled batches, sharing the predict and objective closures; a split waits for an A/B in benches/plan.rs on an idle machine
/// Optimise `trivial` (the views after the ones already fused) starting
/// from the fused quality `q_start` (per face, prior included). With
/// `clearance`, a polled state whose pose, or whose straight move from the
/// previous view or to the next, brings the housings closer than the
/// clearance (to each other, the mesh or the tank) is dropped before it is
/// predicted; the start path is kept as given.
#[allow(clippy::too_many_arguments)]
pub fn optimise_path(
    model: &ScanModel,
    trivial: &[View],
    q_start: &[f64],
    template: LightTemplate,
    env: &TravelEnvelope,
    s: &PathSearchSettings,
    predictor: &PredictorSettings,
    clearance: Option<&ClearanceModel>,
) -> PathResult {
    let nv = trivial.len();
    let n = nv * DOF_PER_VIEW;
    let mut bounds = Vec::with_capacity(n);
    let mut x0 = Vec::with_capacity(n);
    for v in trivial {
        let x = to_vars(v);
        let c_alt = v.camera_position_m.z;
        let l_alt = v.light.position.z;
        let pos = |c: f64, lo_env: f64, hi_env: f64| Bound {
            lo: (c - s.position_halfwidth_m).max(lo_env),
            hi: (c + s.position_halfwidth_m).min(hi_env),
        };
        let alt = |z: f64| Bound {
            lo: (z * s.altitude_range.0).max(env.min_m.z),
            hi: (z * s.altitude_range.1).min(env.max_m.z),
        };
        let tilt = |t: f64| Bound { lo: -t, hi: t };
        bounds.extend([
            pos(x[0], env.min_m.x, env.max_m.x),
            pos(x[1], env.min_m.y, env.max_m.y),
            alt(c_alt),
            tilt(s.max_camera_tilt_rad),
            tilt(s.max_camera_tilt_rad),
            pos(x[5], env.min_m.x, env.max_m.x),
            pos(x[6], env.min_m.y, env.max_m.y),
            alt(l_alt),
            tilt(s.max_light_tilt_rad),
            tilt(s.max_light_tilt_rad),
        ]);
        x0.extend(x);
    }
    // unit-scaled start, clamped into the bounds
    let scale = |i: usize, x: f64| {
        let b = bounds[i];
        if b.hi > b.lo {
            ((x - b.lo) / (b.hi - b.lo)).clamp(0.0, 1.0)
        } else {
            0.5
        }
    };
    let unscale = |i: usize, y: f64| {
        let b = bounds[i];
        b.lo + (b.hi - b.lo) * y
    };
    let mut y: Vec<f64> = x0.iter().enumerate().map(|(i, &x)| scale(i, x)).collect();
    let view_of = |y: &[f64], v: usize| -> View {
        let xs: Vec<f64> = (0..DOF_PER_VIEW)
            .map(|j| unscale(v * DOF_PER_VIEW + j, y[v * DOF_PER_VIEW + j]))
            .collect();
        from_vars(&xs, template)
    };
    let faces = model.faces();
    let predict = |view: &View| densify(&predict_view(model, view, predictor), faces);
    let lambda = &model.lambda;
    let objective = |qs: &[Vec<f64>]| -> f64 {
        (0..faces)
            .map(|k| {
                let add: f64 = qs.iter().map(|q| q[k]).sum();
                if add > 0.0 {
                    lambda[k] * 0.5 * (add / q_start[k]).ln_1p()
                } else {
                    0.0
                }
            })
            .sum()
    };
    // Start from the trivial views as given (clamping may move them).
    let mut views: Vec<View> = (0..nv).map(|v| view_of(&y, v)).collect();
    let mut qs: Vec<Vec<f64>> = views.par_iter().map(predict).collect();
    let mut evaluations = nv;
    let initial_gain = objective(&qs);
    let mut best = initial_gain;
    let mut step = s.initial_step;
    let mut rng = ChaCha8Rng::seed_from_u64(s.seed);
    let mut iterations = 0;
    while iterations < s.iterations && step >= s.min_step {
        iterations += 1;
        let mut polls: Vec<(usize, f64)> = (0..n).flat_map(|i| [(i, step), (i, -step)]).collect();
        polls.shuffle(&mut rng);
        let mut improved = false;
        for batch in polls.chunks(s.batch.max(1)) {
            let trials: Vec<Option<Trial>> = batch
                .par_iter()
                .map(|&(i, d)| {
                    let yi = y[i] + d;
                    if !(0.0..=1.0).contains(&yi) {
                        return None;
                    }
                    let mut yt = y.clone();
                    yt[i] = yi;
                    let v = i / DOF_PER_VIEW;
                    let view = view_of(&yt, v);
                    if let Some(m) = clearance {
                        let st = rig_state(&view);
                        let blocked = m.check_pose(&st).is_err()
                            || (v > 0
                                && m.check_move(&rig_state(&views[v - 1]), &st, Timing::Together)
                                    .is_err())
                            || (v + 1 < nv
                                && m.check_move(&st, &rig_state(&views[v + 1]), Timing::Together)
                                    .is_err());
                        if blocked {
                            return None;
                        }
                    }
                    let q = predict(&view);
                    let mut trial_qs: Vec<&[f64]> = qs.iter().map(|q| q.as_slice()).collect();
                    trial_qs[v] = &q;
                    let g: f64 = (0..faces)
                        .map(|k| {
                            let add: f64 = trial_qs.iter().map(|q| q[k]).sum();
                            if add > 0.0 {
                                lambda[k] * 0.5 * (add / q_start[k]).ln_1p()
                            } else {
                                0.0
                            }
                        })
                        .sum();
                    Some((g, v, yt, view, q))
                })
                .collect();
            evaluations += trials.iter().flatten().count();
            let winner = trials
                .into_iter()
                .flatten()
                .filter(|t| t.0 > best * (1.0 + 1e-9) + 1e-12)
                .max_by(|a, b| a.0.total_cmp(&b.0));
            if let Some((g, v, yt, view, q)) = winner {
                best = g;
                y = yt;
                views[v] = view;
                qs[v] = q;
                improved = true;
                break;
            }
        }
        if !improved {
            step *= 0.5;
        }
    }
    PathResult {
        views,
        initial_gain,
        gain: best,
        evaluations,
        iterations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tilts_round_trip() {
        for (tx, ty) in [(0.0, 0.0), (0.2, -0.3), (-0.5, 0.4)] {
            let d = direction_from_tilts(tx, ty);
            assert!((d.norm() - 1.0).abs() < 1e-12 && d.z < 0.0);
            let (a, b) = tilts_from_direction(d);
            assert!((a - tx).abs() < 1e-12 && (b - ty).abs() < 1e-12, "{a} {b}");
        }
        // straight down
        assert!((direction_from_tilts(0.0, 0.0) + Vec3::Z).norm() < 1e-15);
    }

    /// Whether every pose of `views`, and every straight move from one to
    /// the next, keeps the clearance.
    fn all_clear(m: &ClearanceModel, views: &[View]) -> bool {
        views.iter().all(|v| m.check_pose(&rig_state(v)).is_ok())
            && views.windows(2).all(|w| {
                m.check_move(&rig_state(&w[0]), &rig_state(&w[1]), Timing::Together)
                    .is_ok()
            })
    }

    // long: one test scenario: the same search without and with the clearance model in a tight tank
    /// The search moves the cube's views out of a tank fitted tightly
    /// around the start path when nothing stops it; with the clearance
    /// model it keeps every pose and move inside (and so fails if the
    /// check on polled states is removed).
    #[test]
    fn polled_states_that_collide_are_dropped() {
        use crate::clearance::{Housing, HousingShape, Tank};
        use crate::estimate::{FaceFusion, QualityParams};
        use crate::geometry::Bvh;
        use crate::optics::{Medium, Sensor};
        use crate::plan::frames::{frame_quality, render_view};
        use crate::plan::model::r_min_from_nadir;
        use crate::plan::simulate::SimConfig;

        let scene = crate::scenes::builtin("cube").unwrap();
        let bvh = Bvh::new(&scene.surface.mesh);
        let mut cfg = SimConfig::for_scene("cube").unwrap();
        (cfg.width, cfg.height) = (40, 30);
        let k = cfg.intrinsics();
        let setup = &scene.setup;
        let model = ScanModel::new(
            &scene.surface,
            &bvh,
            Medium::new(scene.medium.0, scene.medium.1),
            Sensor::default(),
            k,
            cfg.rho_bar,
            QualityParams::new(r_min_from_nadir(&k, setup.altitude_m, cfg.r_min_fraction)),
        );
        let view_at = |c: Vec3, offset: Vec3| View {
            camera_position_m: c,
            camera_forward: -Vec3::Z,
            camera_up: Vec3::Y,
            light: cfg.light.at(c + offset, -Vec3::Z),
        };
        // the fused quality after v(0), as the scan plans from it
        let v0 = view_at(setup.camera_positions_m[0], setup.initial_baseline_m);
        let frame = render_view(&model, &v0, &cfg.render);
        let (_, q) = frame_quality(&model, &frame, None).unwrap();
        let mut fusion = FaceFusion::new(model.lambda.clone());
        fusion.add_view(&q).unwrap();
        let q_start = fusion.q_ml();
        let trivial: Vec<View> = setup.camera_positions_m[1..3]
            .iter()
            .map(|&c| view_at(c, setup.fixed_baseline_m))
            .collect();

        // Small housings; tank walls 3 cm outside the start path's devices.
        let housing = Housing {
            shape: HousingShape::Cylinder {
                radius_m: 0.005,
                length_m: 0.01,
            },
            offset_m: Vec3::ZERO,
            tilt_rad: [0.0, 0.0],
        };
        let points: Vec<Vec3> = trivial
            .iter()
            .flat_map(|v| [v.camera_position_m, v.light.position])
            .collect();
        let lo = points
            .iter()
            .fold(Vec3::splat(f64::INFINITY), |a, &p| a.min(p));
        let hi = points
            .iter()
            .fold(Vec3::splat(f64::NEG_INFINITY), |a, &p| a.max(p));
        let margin_m = 0.03;
        let tank = Tank {
            min_m: Vec3::new(lo.x - margin_m, lo.y - margin_m, -10.0),
            max_m: [hi.x + margin_m, hi.y + margin_m],
        };
        let clearance = ClearanceModel::new(housing, housing, None, Some(tank), 0.005).unwrap();
        assert!(all_clear(&clearance, &trivial), "the start path is clear");

        let ps = PathSearchSettings {
            iterations: 4,
            ..cfg.path.unwrap()
        };
        let env = TravelEnvelope::unbounded();
        let run = |m: Option<&ClearanceModel>| {
            optimise_path(
                &model,
                &trivial,
                &q_start,
                cfg.light,
                &env,
                &ps,
                &cfg.predictor,
                m,
            )
        };
        let free = run(None);
        assert!(free.gain > free.initial_gain);
        assert!(
            !all_clear(&clearance, &free.views),
            "the unchecked search stayed inside the tank: the test shows nothing"
        );
        let checked = run(Some(&clearance));
        assert!(
            all_clear(&clearance, &checked.views),
            "a colliding state was kept: {:?}",
            checked
                .views
                .iter()
                .map(|v| clearance.check_pose(&rig_state(v)))
                .collect::<Vec<_>>()
        );
        // Dropped states are not predicted.
        assert!(checked.evaluations < free.evaluations);
        assert!(checked.gain >= checked.initial_gain);
    }
}
