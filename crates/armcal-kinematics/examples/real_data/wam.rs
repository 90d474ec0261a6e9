//! The Barrett WAM (laser tracker): model variants from geometry to gravity compliance.

use super::*;

pub(super) fn wam() {
    let dir = repo("data/wam-laser-tracker");
    let train = |dirs| read_samples(&dir.join("wam_grid.csv"), 7, dirs);
    let test = |dirs| read_samples(&dir.join("wam_random.csv"), 7, dirs);
    // The nominal model reproduces the authors' targets (x_nominal) after a rigid tool/base fit?
    let nominal = wam_nominal();
    {
        let d = read_dataset_with_extras(&dir.join("wam_grid.csv"), Some(7), &[]).expect("grid");
        let text = std::fs::read_to_string(dir.join("wam_grid.csv")).expect("grid");
        let head: Vec<&str> = text.lines().next().unwrap_or("").split(',').collect();
        let xi = head
            .iter()
            .position(|h| *h == "x_nominal")
            .expect("x_nominal");
        let nominal_samples: Vec<Sample> = text
            .lines()
            .skip(1)
            .zip(&d.dataset.measurements)
            .map(|(line, m)| {
                let f: Vec<f64> = line.split(',').map(|v| v.parse().unwrap_or(0.0)).collect();
                Sample {
                    q: m.q.clone(),
                    dirs: None,
                    targets: vec![Some(Point3::new(f[xi], f[xi + 1], f[xi + 2]))],
                }
            })
            .collect();
        let mut k = Kinematics::new(&nominal).expect("wam");
        let geo = free_where(&k, |id| matches!(id, ParamId::Base(_) | ParamId::Tool(_)));
        fit(&mut k, &nominal_samples, &geo);
        let d = distances_mm(&k, &nominal_samples);
        println!(
            "WAM nominal (libbarrett standard DH) vs the authors' targets after a base+tool fit: mean {:.4} mm, max {:.4} mm",
            mean(&d),
            d.iter().copied().fold(0.0, f64::max)
        );
        let mut k = Kinematics::new(&nominal).expect("wam");
        fit(&mut k, &train(false), &geo);
        println!(
            "uncalibrated (nominal, base+tool fitted): train {:.3} mm, test {:.3} mm",
            mean(&distances_mm(&k, &train(false))),
            mean(&distances_mm(&k, &test(false)))
        );
    }
    let geometric = nominal.clone();
    // Compliance on joints 2-4, the cable-driven joints that carry the arm's weight (joint 1 is vertical and
    // carries none; the wrist joints carry almost none, so their compliance would only fit noise).
    let compliant = with_terms(&nominal, |i, r| {
        if (1..4).contains(&i) {
            r.terms.compliance = Some(Compliance {
                joint: 0.0,
                transversal: None,
            });
        }
    });
    let transversal = with_terms(&nominal, |i, r| {
        if (1..4).contains(&i) {
            r.terms.compliance = Some(Compliance {
                joint: 0.0,
                transversal: Some([0.0, 0.0]),
            });
        }
    });
    let nonlinear = |m: &Model| with_terms(m, |_, r| r.terms.nonlinear = Some([0.0, 0.0]));
    let backlash = |m: &Model| with_terms(m, |_, r| r.terms.backlash = Some(0.0));
    let payload = |m: &Model| {
        let mut m = m.clone();
        if let Some(r) = m.rows.last_mut() {
            r.terms.mass = Some(PointMass {
                kg: 1.0,
                position: [0.0, 0.0, 0.0],
            });
        }
        m
    };
    let geo = || Box::new(|id: &ParamId| is_geometric(id)) as Box<dyn Fn(&ParamId) -> bool>;
    let geo_gain = || {
        Box::new(|id: &ParamId| is_geometric(id) || matches!(id, ParamId::Gain { .. }))
            as Box<dyn Fn(&ParamId) -> bool>
    };
    let with_comp = |extra: fn(&ParamId) -> bool| {
        Box::new(move |id: &ParamId| {
            is_geometric(id)
                || matches!(id, ParamId::Gain { .. } | ParamId::Compliance { .. })
                || extra(id)
        }) as Box<dyn Fn(&ParamId) -> bool>
    };
    let none = |_: &ParamId| false;
    let nl = |id: &ParamId| matches!(id, ParamId::Nonlinear { .. });
    let bk = |id: &ParamId| matches!(id, ParamId::Backlash { .. });
    let pay = |id: &ParamId| {
        matches!(
            id,
            ParamId::Mass {
                row: 6,
                field: MassField::Kg
            }
        )
    };
    let variants = vec![
        Variant {
            name: "geometric (DH, base, tool)",
            model: geometric.clone(),
            free: geo(),
            dirs: false,
        },
        Variant {
            name: "+ gains",
            model: geometric.clone(),
            free: geo_gain(),
            dirs: false,
        },
        Variant {
            name: "+ gains + joint compliance (nominal masses)",
            model: compliant.clone(),
            free: with_comp(none),
            dirs: false,
        },
        Variant {
            name: "+ gains + joint compliance + payload mass",
            model: payload(&compliant),
            free: with_comp(pay),
            dirs: false,
        },
        Variant {
            name: "+ gains + joint + transversal compliance",
            model: transversal.clone(),
            free: with_comp(none),
            dirs: false,
        },
        Variant {
            name: "+ gains + joint compliance + non-linearity",
            model: nonlinear(&compliant),
            free: with_comp(nl),
            dirs: false,
        },
        Variant {
            name: "+ gains + joint compliance + backlash (dir from step order)",
            model: backlash(&compliant),
            free: with_comp(bk),
            dirs: true,
        },
        Variant {
            name: "+ gains + backlash (no compliance)",
            model: backlash(&geometric),
            free: Box::new(|id: &ParamId| {
                is_geometric(id) || matches!(id, ParamId::Gain { .. } | ParamId::Backlash { .. })
            }),
            dirs: true,
        },
        Variant {
            name: "+ gains + joint + transversal compliance + backlash",
            model: backlash(&transversal),
            free: with_comp(bk),
            dirs: true,
        },
        Variant {
            name: "+ gains + joint compliance + backlash + non-linearity",
            model: nonlinear(&backlash(&compliant)),
            free: with_comp(|id| {
                matches!(id, ParamId::Backlash { .. } | ParamId::Nonlinear { .. })
            }),
            dirs: true,
        },
        Variant {
            name: "+ gains + joint compliance (equilibrium) + backlash",
            model: {
                let mut m = backlash(&compliant);
                m.statics.solve = StaticSolve::Equilibrium;
                m
            },
            free: with_comp(bk),
            dirs: true,
        },
        Variant {
            name: "+ gains + non-linearity (no compliance)",
            model: nonlinear(&geometric),
            free: Box::new(|id: &ParamId| {
                is_geometric(id) || matches!(id, ParamId::Gain { .. } | ParamId::Nonlinear { .. })
            }),
            dirs: false,
        },
    ];
    run_variants(variants, &train, &test);
}
