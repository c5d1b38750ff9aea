//! Diagnostics written at trace level only.

use super::{Ctx, HeldSpec};
use nalgebra::{Isometry3, Vector3};
use rummage_robot::collision::{CheckOptions, ExemptScope, Exemption};
use rummage_robot::environment::Environment;
use rummage_robot::IkTarget;

impl Ctx<'_> {
    /// Traces why no IK solution of a put-down was accepted: what the
    /// unconstrained solution meets (the held object against the arm, the
    /// arm against the scene).
    pub(super) fn trace_place_ik(&self, h: &HeldSpec, tool: &Isometry3<f64>, seed: &[f64]) {
        let Ok(s) = self
            .model()
            .solve_ik(&IkTarget::pose(*tool), Some(seed), &self.ik)
        else {
            let z = tool.rotation * Vector3::z();
            tracing::trace!(
                "place IK: no solution at all (tool at {:.3?}, approach {:.2?})",
                tool.translation.vector.as_slice(),
                z.as_slice()
            );
            return;
        };
        let view = self.view();
        let links = CheckOptions {
            held: Some(h.full()),
            all_contacts: true,
            ..Default::default()
        };
        let robot = CheckOptions {
            exemptions: vec![Exemption {
                object: h.id.0,
                scope: ExemptScope::All,
            }],
            all_contacts: true,
            ..Default::default()
        };
        let own = view.exact_check_config(&Environment::new(), &s.q, &links);
        let scene = view.exact_check_config(self.env, &s.q, &robot);
        let z = tool.rotation * Vector3::z();
        tracing::trace!(
            "place IK rejected (tool at {:.3?}, approach {:.2?}, start {:.2?}, solution {:.2?}): held object and arm: {}; arm and scene: {}",
            tool.translation.vector.as_slice(),
            z.as_slice(),
            seed,
            s.q,
            own.describe(self.model()).join("; "),
            scene.describe(self.model()).join("; ")
        );
    }
}
