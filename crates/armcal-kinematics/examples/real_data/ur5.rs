//! The UR5 (laser tracker): geometry and the terms beyond it.

use super::*;

/// The UR5 of `data/ur5-laser-tracker` with the new terms offered: they must not make it worse.
/// Masses and centres of mass: Universal Robots' published UR5 dynamics parameters (DH link frames).
pub(super) fn ur5() {
    let dir = repo("data/ur5-laser-tracker");
    let load = |file: &str, dirs: bool| {
        let mut s = read_samples(&dir.join(file), 6, false);
        if dirs {
            dirs_from_order(&mut s);
        }
        s
    };
    let masses = [
        (3.7, [0.0, -0.02561, 0.00193]),
        (8.393, [0.2125, 0.0, 0.11336]),
        (2.33, [0.15, 0.0, 0.0265]),
        (1.219, [0.0, -0.0018, 0.01634]),
        (1.219, [0.0, 0.0018, 0.01634]),
        (0.1879, [0.0, 0.0, -0.001159]),
    ];
    let mut nominal = builtin("ur5").expect("ur5");
    for (r, (kg, position)) in nominal.rows.iter_mut().zip(masses) {
        r.terms.mass = Some(PointMass { kg, position });
    }
    let compliant = with_terms(&nominal, |i, r| {
        if (1..4).contains(&i) {
            r.terms.compliance = Some(Compliance {
                joint: 0.0,
                transversal: None,
            });
        }
    });
    let backlash = with_terms(&compliant, |_, r| r.terms.backlash = Some(0.0));
    let nonlinear = with_terms(&compliant, |_, r| r.terms.nonlinear = Some([0.0, 0.0]));
    let g = |extra: fn(&ParamId) -> bool| {
        Box::new(move |id: &ParamId| is_geometric(id) || extra(id)) as Box<dyn Fn(&ParamId) -> bool>
    };
    let variants = vec![
        Variant {
            name: "geometric (DH, base, tool)",
            model: nominal.clone(),
            free: g(|_| false),
            dirs: false,
        },
        Variant {
            name: "+ gains",
            model: nominal.clone(),
            free: g(|id| matches!(id, ParamId::Gain { .. })),
            dirs: false,
        },
        Variant {
            name: "+ joint compliance",
            model: compliant.clone(),
            free: g(|id| matches!(id, ParamId::Compliance { .. })),
            dirs: false,
        },
        Variant {
            name: "+ joint compliance + backlash (dir from row order)",
            model: backlash,
            free: g(|id| matches!(id, ParamId::Compliance { .. } | ParamId::Backlash { .. })),
            dirs: true,
        },
        Variant {
            name: "+ joint compliance + non-linearity",
            model: nonlinear,
            free: g(|id| matches!(id, ParamId::Compliance { .. } | ParamId::Nonlinear { .. })),
            dirs: false,
        },
    ];
    run_variants(variants, &|d| load("ur5_grid.csv", d), &|d| {
        load("ur5_random.csv", d)
    });
}
