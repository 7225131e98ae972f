//! The LARAP non-rigid ICP loop: correspondences, pruning, the γ schedule,
//! landmarks and the stopping rule around [`LarapSystem`].
//!
//! One outer (ICP) iteration:
//! 1. deformed vertices v = A x and their normals (area-weighted);
//! 2. correspondences: the closest target point of every vertex (kd-tree
//!    built once per target), kept when closer than the stage's
//!    `max_distance_m` and when the vertex normal and the target normal are
//!    less than `max_normal_angle_deg` apart; optionally also target →
//!    template (the closest deformed vertex of every `reverse_stride`-th
//!    target point, pruned the same way), so a partial scan pulls only the
//!    part of the template it sees; landmarks with their own weight;
//! 3. one numeric factorisation for the new weights, then
//!    `inner_iterations` local/global steps;
//! 4. stop the stage when the relative change of E = γE_reg + E_cons is
//!    below `relative_energy_tol` or after its `max_iterations`.
//!
//! Point-to-plane (option): the target of a correspondence is replaced by
//! the foot of the current vertex on the target's tangent plane,
//! t̃ = v + n nᵀ(t − v). Its point-to-point energy ‖v' − t̃‖² equals the
//! point-to-plane distance (nᵀ(v' − t))² plus a tangential term that holds
//! the vertex where it is along the plane for this iteration (a
//! fixed-tangent approximation); it keeps the three coordinates decoupled,
//! so the same factorisation serves all three right-hand sides.
//!
//! Every vertex also carries a tiny `anchor_weight` constraint to its
//! current position: a lattice piece that loses all its correspondences
//! keeps a positive definite system and stays where it is.
use super::LarapError;
use super::lattice::{Lattice, LatticeOptions};
use super::solver::{Constraint, LarapSystem, rotation_from_covariance};
use crate::geom::{KdTree, PointCloud, TriMesh};
use glam::{DMat3, DVec3, Vec3};
use std::time::{Duration, Instant};

/// One stage of the stiff-to-flexible schedule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stage {
    /// Regularisation weight γ (dimensionless; E_reg and E_cons are both in
    /// m², E_cons has weight 1 per correspondence).
    pub gamma: f64,
    /// Outer (ICP) iterations at most.
    pub max_iterations: usize,
    /// Correspondences farther apart are dropped (m).
    pub max_distance_m: f32,
}

/// Options of [`LarapSolver`].
#[derive(Debug, Clone, PartialEq)]
pub struct LarapOptions {
    /// The proxy lattice.
    pub lattice: LatticeOptions,
    /// The γ schedule, stiff first.
    pub stages: Vec<Stage>,
    /// Local/global steps per outer iteration.
    pub inner_iterations: usize,
    /// Correspondences whose normals differ more are dropped (degrees).
    pub max_normal_angle_deg: f32,
    /// Point-to-plane instead of point-to-point (module docs).
    pub point_to_plane: bool,
    /// Also use target → template correspondences (module docs).
    pub reverse_correspondences: bool,
    /// Every how many target points one reverse correspondence is made.
    pub reverse_stride: usize,
    /// At most this many reverse queries per iteration: the stride grows
    /// for large targets (0: no cap).
    pub max_reverse_points: usize,
    /// Weight of a reverse correspondence.
    pub reverse_weight: f64,
    /// Weight of a landmark pair.
    pub landmark_weight: f64,
    /// A stage ends when |ΔE| / E is below this.
    pub relative_energy_tol: f64,
    /// Weight pulling every vertex to its current position (module docs).
    pub anchor_weight: f64,
    /// Local/global steps fitting the lattice to the starting pose.
    pub init_iterations: usize,
}

impl Default for LarapOptions {
    /// The measured defaults of docs/larap.md.
    fn default() -> Self {
        LarapOptions {
            lattice: LatticeOptions::default(),
            stages: vec![
                Stage {
                    gamma: 10.0,
                    max_iterations: 5,
                    max_distance_m: 0.10,
                },
                Stage {
                    gamma: 2.0,
                    max_iterations: 5,
                    max_distance_m: 0.05,
                },
                Stage {
                    gamma: 0.5,
                    max_iterations: 5,
                    max_distance_m: 0.03,
                },
                Stage {
                    gamma: 0.1,
                    max_iterations: 5,
                    max_distance_m: 0.02,
                },
            ],
            inner_iterations: 2,
            max_normal_angle_deg: 60.0,
            point_to_plane: true,
            reverse_correspondences: false,
            reverse_stride: 4,
            max_reverse_points: 0,
            reverse_weight: 1.0,
            landmark_weight: 10.0,
            relative_energy_tol: 1e-3,
            anchor_weight: 1e-6,
            init_iterations: 10,
        }
    }
}

/// What happened in one outer iteration.
#[derive(Debug, Clone, PartialEq)]
pub struct IterationReport {
    /// Index of the stage.
    pub stage: usize,
    /// γ of the stage.
    pub gamma: f64,
    /// E_reg after the iteration (m²).
    pub e_reg: f64,
    /// E_cons after the iteration (m², weighted, anchors included).
    pub e_cons: f64,
    /// Correspondences kept (forward + reverse, landmarks not counted).
    pub kept: usize,
    /// Mean distance of the kept forward correspondences before the
    /// iteration's solve (m).
    pub mean_distance_m: f64,
    /// Nearest-neighbour search (and pruning).
    pub nn_time: Duration,
    /// Numeric factorisation and the global steps.
    pub solve_time: Duration,
    /// Local steps (rotation fits).
    pub rotation_time: Duration,
}

/// Why the registration stopped. Every variant comes with a usable result.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// The last stage's relative energy change fell below the tolerance.
    Converged,
    /// The last stage ran all its iterations (the result is the last
    /// iterate, usually still good).
    MaxIterations,
    /// An iteration found no correspondence (target too far or no normals
    /// agreeing); the result is the pose before it.
    NoCorrespondences,
}

/// The registered template.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// Deformed template vertices, template topology (m, target frame).
    pub vertices: Vec<Vec3>,
    /// Deformed lattice nodes (m).
    pub nodes: Vec<DVec3>,
    /// One report per outer iteration.
    pub iterations: Vec<IterationReport>,
    /// Why it stopped.
    pub termination: Termination,
}

/// The lattice and its symbolic factorisation of one template, reused across
/// a batch of targets.
pub struct LarapSolver {
    template: TriMesh,
    options: LarapOptions,
    system: LarapSystem,
}

impl LarapSolver {
    /// Embeds `template` (m) in its lattice and analyses the system.
    pub fn new(template: &TriMesh, options: LarapOptions) -> Result<LarapSolver, LarapError> {
        check_options(&options)?;
        let lattice = Lattice::build(template, &options.lattice)?;
        let system = LarapSystem::new(lattice)?;
        Ok(LarapSolver {
            template: template.clone(),
            options,
            system,
        })
    }

    /// The lattice.
    pub fn lattice(&self) -> &Lattice {
        self.system.lattice()
    }

    /// The options.
    pub fn options(&self) -> &LarapOptions {
        &self.options
    }

    /// Registers the template to `target` (m, with normals). `init` is a
    /// starting pose of the template's vertices (e.g. from a rigid or
    /// articulated alignment; `None`: the template as it is); `landmarks`
    /// pairs a template vertex with a target position (m).
    pub fn register(
        &mut self,
        target: &PointCloud,
        init: Option<&[Vec3]>,
        landmarks: &[(u32, Vec3)],
    ) -> Result<Registration, LarapError> {
        let nv = self.template.positions.len();
        let normals = check_target(target)?;
        if let Some(init) = init {
            if init.len() != nv {
                return Err(LarapError::Input {
                    field: "init".into(),
                    problem: format!("{} positions for a template of {nv} vertices", init.len()),
                });
            }
            if let Some(i) = init.iter().position(|p| !p.is_finite()) {
                return Err(LarapError::Input {
                    field: format!("init[{i}]"),
                    problem: "non-finite position".into(),
                });
            }
        }
        for (k, (v, p)) in landmarks.iter().enumerate() {
            if *v as usize >= nv {
                return Err(LarapError::Input {
                    field: format!("landmarks[{k}].vertex"),
                    problem: format!("vertex {v} does not exist (template has {nv})"),
                });
            }
            if !p.is_finite() {
                return Err(LarapError::Input {
                    field: format!("landmarks[{k}].target"),
                    problem: "non-finite position".into(),
                });
            }
        }
        let o = self.options.clone();
        let reverse_stride = if o.max_reverse_points > 0 {
            o.reverse_stride
                .max(target.positions.len().div_ceil(o.max_reverse_points))
        } else {
            o.reverse_stride
        };
        let tree = KdTree::build(&target.positions);
        let mut x = match init {
            Some(init) => self.fit_to_pose(init)?,
            None => self.system.lattice().nodes.clone(),
        };
        let mut mesh = self.template.clone();
        let cos_max = f64::from(o.max_normal_angle_deg).to_radians().cos() as f32;
        let mut reports = Vec::new();
        let mut termination = Termination::MaxIterations;
        let mut rotations = self.system.fit_rotations(&x)?;
        'stages: for (si, stage) in o.stages.iter().enumerate() {
            let mut previous: Option<f64> = None;
            let last_stage = si + 1 == o.stages.len();
            for _ in 0..stage.max_iterations {
                let t0 = Instant::now();
                mesh.positions = self.system.lattice().vertex_positions(&x);
                let vn = mesh.vertex_normals();
                let max_d_sq = stage.max_distance_m * stage.max_distance_m;
                let hits = tree.nearest_batch(&mesh.positions);
                let mut constraints = Vec::with_capacity(nv * 2 + landmarks.len());
                let mut dist_sum = 0.0;
                let mut forward = 0usize;
                let project = |v: Vec3, t: Vec3, n: Vec3| -> DVec3 {
                    if o.point_to_plane {
                        (v + n * n.dot(t - v)).as_dvec3()
                    } else {
                        t.as_dvec3()
                    }
                };
                for (v, hit) in hits.iter().enumerate() {
                    let Some(hit) = hit else { continue };
                    if hit.dist_sq > max_d_sq || vn[v].dot(normals[hit.index]) < cos_max {
                        continue;
                    }
                    dist_sum += f64::from(hit.dist_sq.sqrt());
                    forward += 1;
                    constraints.push(Constraint {
                        vertex: v as u32,
                        target: project(
                            mesh.positions[v],
                            target.positions[hit.index],
                            normals[hit.index],
                        ),
                        weight: 1.0,
                    });
                }
                let mut kept = forward;
                if o.reverse_correspondences {
                    let vtree = KdTree::build(&mesh.positions);
                    let queries: Vec<Vec3> = target
                        .positions
                        .iter()
                        .step_by(reverse_stride)
                        .copied()
                        .collect();
                    let rhits = vtree.nearest_batch(&queries);
                    for (q, hit) in rhits.iter().enumerate() {
                        let Some(hit) = hit else { continue };
                        let ti = q * reverse_stride;
                        if hit.dist_sq > max_d_sq || vn[hit.index].dot(normals[ti]) < cos_max {
                            continue;
                        }
                        kept += 1;
                        constraints.push(Constraint {
                            vertex: hit.index as u32,
                            target: project(
                                mesh.positions[hit.index],
                                target.positions[ti],
                                normals[ti],
                            ),
                            weight: o.reverse_weight,
                        });
                    }
                }
                let nn_time = t0.elapsed();
                if kept == 0 {
                    termination = Termination::NoCorrespondences;
                    break 'stages;
                }
                for &(v, p) in landmarks {
                    constraints.push(Constraint {
                        vertex: v,
                        target: p.as_dvec3(),
                        weight: o.landmark_weight,
                    });
                }
                if o.anchor_weight > 0.0 {
                    for (v, p) in mesh.positions.iter().enumerate() {
                        constraints.push(Constraint {
                            vertex: v as u32,
                            target: p.as_dvec3(),
                            weight: o.anchor_weight,
                        });
                    }
                }
                let mut vertex_weight = vec![0.0; nv];
                for c in &constraints {
                    vertex_weight[c.vertex as usize] += c.weight;
                }
                let t1 = Instant::now();
                self.system.factor(stage.gamma, &vertex_weight)?;
                let rhs = self.system.constraint_rhs(&constraints)?;
                let mut solve_time = t1.elapsed();
                let mut rotation_time = Duration::ZERO;
                for _ in 0..o.inner_iterations {
                    let t = Instant::now();
                    rotations = self.system.fit_rotations(&x)?;
                    rotation_time += t.elapsed();
                    let t = Instant::now();
                    x = self.system.solve(stage.gamma, &rotations, &rhs)?;
                    solve_time += t.elapsed();
                }
                let e_reg = self.system.reg_energy(&x, &rotations)?;
                let e_cons = self.system.cons_energy(&x, &constraints)?;
                reports.push(IterationReport {
                    stage: si,
                    gamma: stage.gamma,
                    e_reg,
                    e_cons,
                    kept,
                    mean_distance_m: if forward > 0 {
                        dist_sum / forward as f64
                    } else {
                        0.0
                    },
                    nn_time,
                    solve_time,
                    rotation_time,
                });
                let e = stage.gamma * e_reg + e_cons;
                if let Some(p) = previous
                    && (p - e).abs() <= o.relative_energy_tol * p.max(f64::MIN_POSITIVE)
                {
                    if last_stage {
                        termination = Termination::Converged;
                    }
                    break;
                }
                previous = Some(e);
            }
        }
        Ok(Registration {
            vertices: self.system.lattice().vertex_positions(&x),
            nodes: x,
            iterations: reports,
            termination,
        })
    }

    /// Lattice node positions reproducing the pose `init` of the template's
    /// vertices: the best rigid motion (Procrustes) of the lattice, then
    /// LARAP steps with every vertex constrained to `init`. Exact for a
    /// rigid `init`.
    fn fit_to_pose(&mut self, init: &[Vec3]) -> Result<Vec<DVec3>, LarapError> {
        let lattice = self.system.lattice();
        let n = init.len() as f64;
        let src: Vec<DVec3> = self
            .template
            .positions
            .iter()
            .map(|p| p.as_dvec3())
            .collect();
        let dst: Vec<DVec3> = init.iter().map(|p| p.as_dvec3()).collect();
        let cs = src.iter().sum::<DVec3>() / n;
        let cd = dst.iter().sum::<DVec3>() / n;
        let mut s = DMat3::ZERO;
        for (p, q) in src.iter().zip(&dst) {
            let (a, b) = (*p - cs, *q - cd);
            s += DMat3::from_cols(a * b.x, a * b.y, a * b.z);
        }
        let q = rotation_from_covariance(&s);
        let mut x: Vec<DVec3> = lattice.nodes.iter().map(|l| q * (*l - cs) + cd).collect();
        let constraints: Vec<Constraint> = dst
            .iter()
            .enumerate()
            .map(|(v, t)| Constraint {
                vertex: v as u32,
                target: *t,
                weight: 1.0,
            })
            .collect();
        let gamma = self.options.stages.first().map_or(1.0, |s| s.gamma);
        self.system.factor(gamma, &vec![1.0; init.len()])?;
        let rhs = self.system.constraint_rhs(&constraints)?;
        for _ in 0..self.options.init_iterations {
            let r = self.system.fit_rotations(&x)?;
            x = self.system.solve(gamma, &r, &rhs)?;
        }
        Ok(x)
    }
}

fn check_target(target: &PointCloud) -> Result<&[Vec3], LarapError> {
    if target.positions.is_empty() {
        return Err(LarapError::Input {
            field: "target.positions".into(),
            problem: "the target cloud is empty".into(),
        });
    }
    let normals = target.normals.as_deref().ok_or_else(|| LarapError::Input {
        field: "target.normals".into(),
        problem: "the target cloud has no normals (needed to prune correspondences)".into(),
    })?;
    if normals.len() != target.positions.len() {
        return Err(LarapError::Input {
            field: "target.normals".into(),
            problem: format!(
                "{} normals for {} points",
                normals.len(),
                target.positions.len()
            ),
        });
    }
    Ok(normals)
}

fn check_options(o: &LarapOptions) -> Result<(), LarapError> {
    if o.stages.is_empty() {
        return Err(LarapError::Option {
            field: "stages",
            expected: "at least one stage",
            got: "none".into(),
        });
    }
    for s in &o.stages {
        if !(s.gamma.is_finite() && s.gamma > 0.0) {
            return Err(LarapError::Option {
                field: "stages[].gamma",
                expected: "a positive number",
                got: format!("{}", s.gamma),
            });
        }
        if !(s.max_distance_m.is_finite() && s.max_distance_m > 0.0) {
            return Err(LarapError::Option {
                field: "stages[].max_distance_m",
                expected: "a positive number of metres",
                got: format!("{}", s.max_distance_m),
            });
        }
    }
    if o.reverse_stride == 0 {
        return Err(LarapError::Option {
            field: "reverse_stride",
            expected: "at least 1",
            got: "0".into(),
        });
    }
    for (field, w) in [
        ("reverse_weight", o.reverse_weight),
        ("landmark_weight", o.landmark_weight),
        ("anchor_weight", o.anchor_weight),
        ("relative_energy_tol", o.relative_energy_tol),
    ] {
        if !(w.is_finite() && w >= 0.0) {
            return Err(LarapError::Option {
                field,
                expected: "a finite number ≥ 0",
                got: format!("{w}"),
            });
        }
    }
    Ok(())
}
