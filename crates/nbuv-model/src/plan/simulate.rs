//! The whole loop on simulated frames (`nbuv simulate`): for a built-in
//! scene, the view v(0), then per strategy the rest of the scan, each view
//! rendered by the real renderer, exposed with sensor noise, descattered
//! and fused per face.
//!
//! Strategies: `fixed_average` (fixed light-camera offset, plain averaging,
//! the "traditional" scan), `fixed_ml` (the same frames, ML fusion),
//! `nbuv_greedy` (per camera position the candidate light with the largest
//! predicted gain, ML fusion) and, where configured, `path_optimised` (the
//! whole path optimised by pattern search from the trivial path, ML
//! fusion) and `nbuv_lookahead` (greedy with one-step lookahead over the
//! best few candidates, beyond the paper).
//!
//! Figures per strategy, over the *scanned surface* (faces some view of
//! some strategy of the run saw; faces a strategy never saw count at the
//! prior): `U = sum lambda_k sigma_k`, the entropy sum, and the
//! lambda-weighted RMSE of the per-face albedo against the ground-truth
//! face mean.

use crate::estimate::gain::entropy_sum_sigma;
use crate::estimate::{
    total_uncertainty, AveragingFusion, Descattered, FaceFusion, QualityParams, ViewQuality,
};
use crate::geometry::{Bvh, Intrinsics, Ray, SpotLight};
use crate::math::Vec3;
use crate::optics::{Medium, Sensor};
use crate::plan::candidates::{paper_288, rig_40, LightTemplate, TravelEnvelope};
use crate::plan::frames::{frame_quality, render_view};
use crate::plan::greedy::{choose_light_lookahead, choose_light_penalised};
use crate::plan::model::{r_min_from_nadir, ScanModel, View};
use crate::plan::path::{optimise_path, PathSearchSettings};
use crate::plan::predict::{CameraGeometry, PredictorSettings};
use crate::plan::PlanError;
use crate::render::RenderSettings;
use crate::scenes::{builtin, BuiltinScene, LightAim};

/// Which candidate light states greedy NBUV searches.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum CandidateSet {
    /// The paper's 288 = 32 positions x 9 orientations; ring radii, m.
    Paper288([f64; 4]),
    /// The rig's 40 horizontal states facing down; ring radii, m.
    Rig40([f64; 5]),
}

/// Configuration of a simulated scan.
#[derive(Debug, Clone)]
pub struct SimConfig {
    /// Built-in scene name.
    pub scene: String,
    /// Frame size, pixels.
    pub width: u32,
    pub height: u32,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f64,
    /// The light's cone and intensity.
    pub light: LightTemplate,
    /// Operating-point albedo rho_bar.
    pub rho_bar: f64,
    /// R_min as a fraction of the nadir resolution at the path altitude.
    pub r_min_fraction: f64,
    /// Noise seed.
    pub seed: u64,
    pub candidates: CandidateSet,
    pub envelope: TravelEnvelope,
    pub render: RenderSettings,
    pub predictor: PredictorSettings,
    /// Path optimisation (None: not run).
    pub path: Option<PathSearchSettings>,
    /// Number of views (default: the scene's).
    pub views: Option<usize>,
    /// Run greedy NBUV (default true).
    pub greedy: bool,
    /// One-step lookahead over this many best immediate candidates
    /// (strategy `nbuv_lookahead`; 0 or 1: not run).
    pub lookahead_top_k: usize,
    /// Travel-length penalty of greedy NBUV, nats per metre the light
    /// moves from its previous position (0: the paper's pure gain).
    pub travel_penalty_nats_per_m: f64,
    /// The housings' clearance model: candidates and path states that
    /// collide are dropped (None: points, as in the paper).
    pub clearance: Option<crate::clearance::ClearanceModel>,
}

impl SimConfig {
    /// The reference configuration of a built-in scene: 160 x 120 frames,
    /// 60 degree field of view, the scene files' light (30 degree cone;
    /// c0 40 000 for hills, 60 000 for cube, 5 000 for tank), rho_bar 0.5,
    /// R_min a quarter of the nadir resolution; hills and cube search the
    /// paper's 288 states (radii 0.1-0.4 x altitude), tank the rig's 40
    /// (radii 2-10 cm); the cube also runs the path optimisation.
    pub fn for_scene(name: &str) -> Result<SimConfig, PlanError> {
        let s = builtin(name).ok_or_else(|| PlanError::UnknownScene(name.to_string()))?;
        let alt = s.setup.altitude_m;
        let (c0, candidates, path) = match name {
            "hills" => (
                40_000.0,
                CandidateSet::Paper288([0.1 * alt, 0.2 * alt, 0.3 * alt, 0.4 * alt]),
                None,
            ),
            "cube" => (
                60_000.0,
                CandidateSet::Paper288([0.1 * alt, 0.2 * alt, 0.3 * alt, 0.4 * alt]),
                Some(PathSearchSettings::for_altitude(alt)),
            ),
            _ => (
                5_000.0,
                CandidateSet::Rig40([0.02, 0.04, 0.06, 0.08, 0.10]),
                None,
            ),
        };
        // The simulation descatters each frame with its own E and B, so the
        // renderer's small quadrature errors cancel; looser refinement
        // tolerances (p99 error of E 0.2% on hills) halve the cost.
        let render = RenderSettings::fast();
        Ok(SimConfig {
            scene: name.to_string(),
            width: 160,
            height: 120,
            hfov_deg: 60.0,
            light: LightTemplate {
                half_angle_rad: 30f64.to_radians(),
                c0,
            },
            rho_bar: 0.5,
            r_min_fraction: 0.25,
            seed: 1,
            candidates,
            envelope: TravelEnvelope::unbounded(),
            render,
            predictor: PredictorSettings::default(),
            path,
            views: None,
            greedy: true,
            travel_penalty_nats_per_m: 0.0,
            lookahead_top_k: 0,
            clearance: None,
        })
    }

    /// The camera intrinsics of the frames.
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics::from_hfov(self.width, self.height, self.hfov_deg.to_radians())
    }
}

/// One view of a strategy.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ViewRecord {
    pub index: usize,
    pub camera_position_m: [f64; 3],
    pub camera_forward: [f64; 3],
    pub light_position_m: [f64; 3],
    pub light_direction: [f64; 3],
    /// Index of the chosen candidate (greedy NBUV only).
    pub candidate: Option<usize>,
    /// Number of candidates searched (greedy NBUV only).
    pub candidates: Option<usize>,
    /// Predicted information gain of the view, nats (planned views).
    pub predicted_gain: Option<f64>,
    /// Decrease of the entropy sum when the view's frame was fused, nats.
    pub realised_gain: f64,
}

/// A fused frame, kept for the texture-atlas fusion and the reports.
#[derive(Debug, Clone)]
pub struct FrameRecord {
    pub view: View,
    pub descattered: Descattered,
    pub face_id: Vec<i32>,
    /// Ground-truth albedo of the point each pixel sees (0: none).
    pub albedo: Vec<f32>,
}

/// One strategy's scan.
#[derive(Debug, Clone)]
pub struct StrategyResult {
    pub name: String,
    pub views: Vec<ViewRecord>,
    /// U over the scanned surface.
    pub total_uncertainty: f64,
    /// U over every face of the mesh.
    pub total_uncertainty_all_faces: f64,
    /// Entropy sum over the scanned surface, nats.
    pub entropy: f64,
    /// lambda-weighted RMSE of the per-face albedo over the scanned surface.
    pub albedo_rmse: f64,
    /// Per-face fused albedo.
    pub rho: Vec<f64>,
    /// Per-face per-patch sigma.
    pub sigma: Vec<f64>,
    /// Per-face summed quality of the views (prior excluded).
    pub q_sum: Vec<f64>,
    /// The frames, in order (v(0) first).
    pub frames: Vec<FrameRecord>,
}

/// The outcome of a simulation.
#[derive(Debug, Clone)]
pub struct SimReport {
    pub scene: String,
    pub seed: u64,
    pub width: u32,
    pub height: u32,
    pub r_min_px_per_m2: f64,
    /// Faces of the scanned surface.
    pub scanned_faces: usize,
    pub strategies: Vec<StrategyResult>,
    /// Ground-truth per-face mean albedo.
    pub truth: Vec<f64>,
    /// Per-face lambda.
    pub lambda: Vec<f64>,
    /// Seconds spent planning (greedy decisions and path search).
    pub planning_seconds: f64,
    /// Seconds spent rendering frames.
    pub render_seconds: f64,
}

impl SimReport {
    /// The strategy called `name`.
    pub fn strategy(&self, name: &str) -> Option<&StrategyResult> {
        self.strategies.iter().find(|s| s.name == name)
    }

    /// The JSON document of `--json`.
    pub fn to_json(&self) -> serde_json::Value {
        let mut strategies = serde_json::Map::new();
        for s in &self.strategies {
            strategies.insert(
                s.name.clone(),
                serde_json::json!({
                    "total_uncertainty": s.total_uncertainty,
                    "total_uncertainty_all_faces": s.total_uncertainty_all_faces,
                    "entropy": s.entropy,
                    "albedo_rmse": s.albedo_rmse,
                    "views": s.views,
                }),
            );
        }
        let views = self
            .strategy("nbuv_greedy")
            .or_else(|| self.strategies.first())
            .map(|s| s.views.clone())
            .unwrap_or_default();
        serde_json::json!({
            "scene": self.scene,
            "seed": self.seed,
            "frame": {"width": self.width, "height": self.height},
            "r_min_px_per_m2": self.r_min_px_per_m2,
            "scanned_faces": self.scanned_faces,
            "planning_seconds": self.planning_seconds,
            "render_seconds": self.render_seconds,
            "strategies": strategies,
            "views": views,
        })
    }
}

/// The light of a fixed-baseline view at `camera` with `offset`.
fn fixed_light(
    bvh: &Bvh,
    camera: Vec3,
    offset: Vec3,
    aim: LightAim,
    t: LightTemplate,
) -> SpotLight {
    let pos = camera + offset;
    match aim {
        LightAim::StraightDown => t.at(pos, -Vec3::Z),
        LightAim::AtViewCentre => {
            let target = bvh
                .cast(&Ray::new(camera, -Vec3::Z), f64::INFINITY)
                .map_or(Vec3::new(camera.x, camera.y, 0.0), |h| {
                    camera - Vec3::Z * h.t
                });
            t.at(pos, target - pos)
        }
    }
}

struct Accumulator {
    name: String,
    ml: FaceFusion,
    avg: Option<AveragingFusion>,
    views: Vec<ViewRecord>,
    frames: Vec<FrameRecord>,
}

impl Accumulator {
    fn new(name: &str, lambda: &[f64], averaging: bool) -> Self {
        Accumulator {
            name: name.to_string(),
            ml: FaceFusion::new(lambda.to_vec()),
            avg: averaging.then(|| AveragingFusion::new(lambda.to_vec())),
            views: Vec::new(),
            frames: Vec::new(),
        }
    }

    fn entropy_all(&self) -> f64 {
        let sigma = self.sigma();
        entropy_sum_sigma(&self.ml.lambda, &sigma)
    }

    fn sigma(&self) -> Vec<f64> {
        match &self.avg {
            Some(a) => a.sigma(),
            None => self.ml.sigma_ml(),
        }
    }

    fn rho(&self) -> Vec<f64> {
        match &self.avg {
            Some(a) => a.rho(),
            None => self.ml.rho_ml(),
        }
    }

    fn add(
        &mut self,
        view: View,
        q: &ViewQuality,
        d: &Descattered,
        frame: &crate::render::Frame,
        planned: Option<(usize, usize, f64)>,
    ) -> Result<(), PlanError> {
        let before = self.entropy_all();
        self.ml.add_view(q)?;
        if let Some(a) = &mut self.avg {
            a.add_view(q)?;
        }
        let after = self.entropy_all();
        self.views.push(ViewRecord {
            index: self.views.len(),
            camera_position_m: view.camera_position_m.to_array(),
            camera_forward: view.camera_forward.to_array(),
            light_position_m: view.light.position.to_array(),
            light_direction: view.light.direction.to_array(),
            candidate: planned.map(|p| p.0),
            candidates: planned.map(|p| p.1),
            predicted_gain: planned.map(|p| p.2),
            realised_gain: before - after,
        });
        self.frames.push(FrameRecord {
            view,
            descattered: d.clone(),
            face_id: frame.face_id.clone(),
            albedo: frame.albedo.iter().map(|&a| a as f32).collect(),
        });
        Ok(())
    }
}

// long: the simulation as one experiment (the fixed baseline, greedy and lookahead, the path search, the report) sharing the timed shoot closure's counters
/// Run the simulation of `cfg`.
pub fn simulate(cfg: &SimConfig) -> Result<SimReport, PlanError> {
    let scene: BuiltinScene =
        builtin(&cfg.scene).ok_or_else(|| PlanError::UnknownScene(cfg.scene.clone()))?;
    let bvh = Bvh::new(&scene.surface.mesh);
    let k = cfg.intrinsics();
    let setup = &scene.setup;
    let r_min = r_min_from_nadir(&k, setup.altitude_m, cfg.r_min_fraction);
    let model = ScanModel::new(
        &scene.surface,
        &bvh,
        Medium::new(scene.medium.0, scene.medium.1),
        Sensor::default(),
        k,
        cfg.rho_bar,
        QualityParams::new(r_min),
    );
    let n_views = cfg
        .views
        .unwrap_or(setup.view_count)
        .min(setup.camera_positions_m.len())
        .max(1);
    let cams = &setup.camera_positions_m[..n_views];
    let mut render_s = 0.0;
    let mut plan_s = 0.0;
    let mut shoot = |view: &View,
                     t: usize|
     -> Result<(crate::render::Frame, Descattered, ViewQuality), PlanError> {
        let t0 = std::time::Instant::now();
        let frame = render_view(&model, view, &cfg.render);
        let x = frame.expose(
            &model.sensor,
            cfg.seed.wrapping_mul(1000).wrapping_add(t as u64),
        );
        let (d, q) = frame_quality(&model, &frame, Some(&x))?;
        render_s += t0.elapsed().as_secs_f64();
        Ok((frame, d, q))
    };

    let down = -Vec3::Z;
    let v0 = View {
        camera_position_m: cams[0],
        camera_forward: down,
        camera_up: Vec3::Y,
        light: fixed_light(
            &bvh,
            cams[0],
            setup.initial_baseline_m,
            setup.light_aim,
            cfg.light,
        ),
    };
    let (f0, d0, q0) = shoot(&v0, 0)?;
    let mut fixed_avg = Accumulator::new("fixed_average", &model.lambda, true);
    let mut fixed_ml = Accumulator::new("fixed_ml", &model.lambda, false);
    let mut greedy = Accumulator::new("nbuv_greedy", &model.lambda, false);
    for a in [&mut fixed_avg, &mut fixed_ml, &mut greedy] {
        a.add(v0, &q0, &d0, &f0, None)?;
    }
    let greedy_cams = if cfg.greedy { cams } else { &cams[..1] };
    let mut path_acc = cfg
        .path
        .map(|_| Accumulator::new("path_optimised", &model.lambda, false));
    if let Some(p) = &mut path_acc {
        p.add(v0, &q0, &d0, &f0, None)?;
    }

    // fixed baseline
    let mut trivial = Vec::new();
    for (t, &c) in cams.iter().enumerate().skip(1) {
        let view = View {
            camera_position_m: c,
            camera_forward: down,
            camera_up: Vec3::Y,
            light: fixed_light(&bvh, c, setup.fixed_baseline_m, setup.light_aim, cfg.light),
        };
        trivial.push(view);
        let (f, d, q) = shoot(&view, t)?;
        fixed_avg.add(view, &q, &d, &f, None)?;
        fixed_ml.add(view, &q, &d, &f, None)?;
    }

    // greedy NBUV (and, if configured, with one-step lookahead)
    let candidates_at = |c: Vec3| -> Result<(Vec<SpotLight>, CameraGeometry), PlanError> {
        let lights: Vec<SpotLight> = match cfg.candidates {
            CandidateSet::Paper288(r) => paper_288(c, r, cfg.light, &cfg.envelope),
            CandidateSet::Rig40(r) => rig_40(c, r, cfg.light, &cfg.envelope),
        };
        let lights = match &cfg.clearance {
            None => lights,
            Some(m) => crate::plan::candidates::clear_of_collisions(
                lights,
                crate::clearance::DeviceState {
                    position_m: c,
                    direction: down,
                },
                m,
                None,
                crate::clearance::Timing::Together,
                &|_| true,
            ),
        };
        if lights.is_empty() {
            return Err(PlanError::NoCandidates(c.to_array()));
        }
        let camera = View {
            camera_position_m: c,
            camera_forward: down,
            camera_up: Vec3::Y,
            light: lights[0],
        }
        .camera(k);
        let geom = CameraGeometry::compute(&model, &camera, &cfg.predictor);
        Ok((lights, geom))
    };
    let mut lookahead = (cfg.lookahead_top_k > 1).then(|| {
        let mut a = Accumulator::new("nbuv_lookahead", &model.lambda, false);
        a.ml = greedy.ml.clone();
        a.views = greedy.views.clone();
        a.frames = greedy.frames.clone();
        a
    });
    let modes: [(Option<&mut Accumulator>, usize); 2] = [
        (Some(&mut greedy), 0),
        (lookahead.as_mut(), cfg.lookahead_top_k),
    ];
    for (acc, top_k) in modes {
        let Some(acc) = acc else { continue };
        let mut next = None;
        for (t, &c) in greedy_cams.iter().enumerate().skip(1) {
            let t0 = std::time::Instant::now();
            let (lights, geom) = match next.take() {
                Some(n) => n,
                None => candidates_at(c)?,
            };
            let q_ml = acc.ml.q_ml();
            let choice = if top_k > 1 {
                let following = match greedy_cams.get(t + 1) {
                    Some(&c2) => Some(candidates_at(c2)?),
                    None => None,
                };
                let ch = choose_light_lookahead(
                    &model,
                    &geom,
                    &lights,
                    &q_ml,
                    &cfg.predictor,
                    following.as_ref().map(|(l, g)| (g, l.as_slice())),
                    top_k,
                );
                next = following;
                ch
            } else {
                let previous = acc.frames.last().map_or(c, |f| f.view.light.position);
                choose_light_penalised(
                    &model,
                    &geom,
                    &lights,
                    &q_ml,
                    &cfg.predictor,
                    previous,
                    cfg.travel_penalty_nats_per_m,
                )
            }
            .ok_or(PlanError::NoCandidates(c.to_array()))?;
            plan_s += t0.elapsed().as_secs_f64();
            let view = View {
                camera_position_m: c,
                camera_forward: down,
                camera_up: Vec3::Y,
                light: lights[choice.index],
            };
            let (f, d, q) = shoot(&view, t)?;
            acc.add(
                view,
                &q,
                &d,
                &f,
                Some((choice.index, lights.len(), choice.gain)),
            )?;
        }
    }

    // path optimisation from the trivial path
    if let (Some(ps), Some(acc)) = (cfg.path, &mut path_acc) {
        let t0 = std::time::Instant::now();
        let q_start = acc.ml.q_ml();
        let r = optimise_path(
            &model,
            &trivial,
            &q_start,
            cfg.light,
            &cfg.envelope,
            &ps,
            &cfg.predictor,
            cfg.clearance.as_ref(),
        );
        plan_s += t0.elapsed().as_secs_f64();
        // per-view predicted gains in sequence
        for (i, view) in r.views.iter().enumerate() {
            let (f, d, q) = shoot(view, i + 1)?;
            acc.add(*view, &q, &d, &f, None)?;
        }
    }

    let mut accs = vec![fixed_avg, fixed_ml];
    if cfg.greedy {
        accs.push(greedy);
    }
    accs.extend(lookahead);
    accs.extend(path_acc);
    let nf = model.faces();
    let scanned: Vec<bool> = (0..nf)
        .map(|k| accs.iter().any(|a| a.ml.q_sum[k] > 0.0))
        .collect();
    let truth: Vec<f64> = (0..nf).map(|f| scene.surface.face_mean_albedo(f)).collect();
    let lambda = model.lambda.clone();
    let strategies = accs
        .into_iter()
        .map(|a| {
            let sigma = a.sigma();
            let rho = a.rho();
            let pick = |v: &[f64]| -> Vec<f64> {
                v.iter()
                    .zip(&scanned)
                    .map(|(&x, &s)| if s { x } else { 0.0 })
                    .collect()
            };
            let lam_s = pick(&lambda);
            let u = total_uncertainty(&lam_s, &sigma);
            let entropy = entropy_sum_sigma(&lam_s, &sigma);
            let (se, w) = (0..nf)
                .filter(|&k| scanned[k])
                .fold((0.0, 0.0), |(se, w), k| {
                    (se + lambda[k] * (rho[k] - truth[k]).powi(2), w + lambda[k])
                });
            StrategyResult {
                name: a.name.clone(),
                views: a.views,
                total_uncertainty: u,
                total_uncertainty_all_faces: total_uncertainty(&lambda, &sigma),
                entropy,
                albedo_rmse: if w > 0.0 { (se / w).sqrt() } else { 0.0 },
                rho,
                sigma,
                q_sum: a.ml.q_sum,
                frames: a.frames,
            }
        })
        .collect();
    Ok(SimReport {
        scene: cfg.scene.clone(),
        seed: cfg.seed,
        width: cfg.width,
        height: cfg.height,
        r_min_px_per_m2: r_min,
        scanned_faces: scanned.iter().filter(|&&s| s).count(),
        strategies,
        truth,
        lambda,
        planning_seconds: plan_s,
        render_seconds: render_s,
    })
}
