//! Rotor finite elements (case III, thesis §2.3.4, Eq. 2.20) against closed forms.
//! Each test states its tolerance and why.

use nalgebra::{DMatrix, SymmetricEigen};
use oilfilm::rotor::{DiskSpec, Dof, LinearBearing, Rotor, RotorSpec, ShaftSection, Supports, THESIS_SPEED_RAD_S, Whirl, dof_index};
use proptest::prelude::*;
use std::f64::consts::PI;

const E: f64 = 210e9;
const RHO: f64 = 7850.0;

fn section(length_m: f64, d_m: f64, rho: f64, shear: bool, elements: usize) -> ShaftSection {
    ShaftSection { length_m, outer_diameter_m: d_m, inner_diameter_m: 0.0, youngs_modulus_pa: E, density_kg_m3: rho, shear_modulus_pa: shear.then_some(80.8e9), elements }
}

fn spec(sections: Vec<ShaftSection>, disks: Vec<DiskSpec>) -> RotorSpec {
    RotorSpec { sections, disks, bearing_positions_m: vec![], crank_position_m: 0.0 }
}

fn ei_rhoa(d: f64, rho: f64) -> (f64, f64) {
    let i = PI * d.powi(4) / 64.0;
    let a = PI * d * d / 4.0;
    (E * i, rho * a)
}

/// (1) Free–free uniform Euler–Bernoulli beam, 12 elements, L/d = 50.
/// Closed form f = (βL)²/(2πL²)·√(EI/ρA), βL = 4.7300, 7.8532. Tolerance 0.5 % (brief);
/// the FE error is O(h⁴) (~0.01 %) and rotary inertia (included) lowers f by
/// ~(βr_g)²/2 ≈ 0.03–0.08 % at L/d = 50. Rigid-body modes: without axial and torsional
/// DOFs a free beam has 4 (translation + tilt in two planes), not 6; they must be
/// < 1e-3 f₁. Each bending frequency appears twice (x and y planes, isotropic).
#[test]
fn free_free_euler_bernoulli_beam() {
    let (l, d) = (1.0, 0.02);
    let r = Rotor::new(spec(vec![section(l, d, RHO, false, 12)], vec![])).unwrap();
    let f = r.natural_frequencies_hz(&Supports::free()).unwrap();
    let (ei, rhoa) = ei_rhoa(d, RHO);
    let cf = |bl: f64| bl * bl / (2.0 * PI * l * l) * (ei / rhoa).sqrt();
    let (f1, f2) = (cf(4.730_040_7), cf(7.853_204_6));
    println!("free-free: FE {:?}", &f[..8]);
    println!("free-free: closed form f1 = {f1:.4} Hz, f2 = {f2:.4} Hz");
    for z in &f[..4] {
        assert!(*z < 1e-3 * f1, "rigid-body mode {z} Hz");
    }
    for (k, fe) in [(4, f1), (5, f1), (6, f2), (7, f2)] {
        let err = (f[k] - fe) / fe;
        println!("  mode {k}: {:.4} Hz, error {:+.4} %", f[k], 100.0 * err);
        assert!(err.abs() < 5e-3);
    }
}

/// (2) Pinned–pinned uniform beam (x, y held by stiff springs at both ends, k = 1e6 ×
/// 48EI/L³): f_n = (nπ/L)²/(2π)·√(EI/ρA), n = 1…3. Tolerance 0.5 %; spring compliance
/// adds ~1e-6, FE and rotary inertia ≤ 0.1 % with 12 elements.
#[test]
fn pinned_pinned_beam_via_stiff_springs() {
    let (l, d) = (1.0, 0.02);
    let r = Rotor::new(spec(vec![section(l, d, RHO, false, 12)], vec![])).unwrap();
    let (ei, rhoa) = ei_rhoa(d, RHO);
    let k = 1e6 * 48.0 * ei / l.powi(3);
    let last = r.n_nodes() - 1;
    let sup = Supports { bearings: vec![LinearBearing::isotropic(0, k, 0.0), LinearBearing::isotropic(last, k, 0.0)], fixed_dofs: vec![] };
    let f = r.natural_frequencies_hz(&sup).unwrap();
    for n in 1..=3 {
        let fe = (n as f64 * PI / l).powi(2) / (2.0 * PI) * (ei / rhoa).sqrt();
        for j in 0..2 {
            let got = f[2 * (n - 1) + j];
            let err = (got - fe) / fe;
            println!("pinned-pinned n={n}: FE {got:.4} Hz, closed form {fe:.4} Hz, error {:+.4} %", 100.0 * err);
            assert!(err.abs() < 5e-3);
        }
    }
    // Same with the ends clamped in x, y by eliminated DOFs: identical within 1e-5.
    let fixed = Supports { bearings: vec![], fixed_dofs: vec![dof_index(0, Dof::X), dof_index(0, Dof::Y), dof_index(last, Dof::X), dof_index(last, Dof::Y)] };
    let g = r.natural_frequencies_hz(&fixed).unwrap();
    for i in 0..6 {
        assert!(((g[i] - f[i]) / g[i]).abs() < 1e-5, "{} vs {}", g[i], f[i]);
    }
}

/// Disk at mid-span of a (nearly) massless simply supported shaft.
fn jeffcott(mass_ratio: f64) -> (Rotor, Supports, f64) {
    let (l, d, m) = (0.6, 0.02, 10.0);
    let (_, a_rho1) = ei_rhoa(d, 1.0);
    // shaft mass = mass_ratio × disk mass
    let rho = mass_ratio * m / (a_rho1 * l);
    let disk = DiskSpec { position_m: l / 2.0, mass_kg: m, polar_inertia_kg_m2: 0.1, diametral_inertia_kg_m2: 0.05 };
    let r = Rotor::new(spec(vec![section(l, d, rho, false, 2)], vec![disk])).unwrap();
    let last = r.n_nodes() - 1;
    let sup = Supports { bearings: vec![], fixed_dofs: vec![dof_index(0, Dof::X), dof_index(0, Dof::Y), dof_index(last, Dof::X), dof_index(last, Dof::Y)] };
    let (ei, _) = ei_rhoa(d, RHO);
    let w = (48.0 * ei / (m * l.powi(3))).sqrt();
    (r, sup, w / (2.0 * PI))
}

/// (3) Jeffcott rotor: ω = √(48EI/(mL³)). Cubic elements are exact for nodal point loads,
/// so the only error is the shaft mass (1e-6 of the disk: Rayleigh shift ≈ ½·17/35·1e-6).
/// Tolerance 1e-5. At speed the mid-span translation is decoupled from the tilt by
/// symmetry, so a forward and a backward mode stay at ω (tolerance 1e-4, state-space
/// Schur with a 1e-3 shaft-mass ratio, whose Rayleigh shift is 2.4e-4 → compared with
/// the corrected √(48EI/((m + 17/35 m_s)L³))).
#[test]
fn jeffcott_disk_on_massless_shaft() {
    let (r, sup, fj) = jeffcott(1e-6);
    let f = r.natural_frequencies_hz(&sup).unwrap();
    println!("Jeffcott: FE {:.6} Hz ×2, closed form {fj:.6} Hz", f[0]);
    assert!(((f[0] - fj) / fj).abs() < 1e-5);
    assert!(((f[1] - fj) / fj).abs() < 1e-5);

    let (r, sup, fj0) = jeffcott(1e-3);
    let fj = fj0 / (1.0 + 17.0 / 35.0 * 1e-3f64).sqrt();
    let modes = r.whirl_modes(&sup, 2000.0).unwrap();
    let near: Vec<_> = modes.iter().filter(|m| ((m.frequency_hz - fj) / fj).abs() < 1e-4).collect();
    println!("Jeffcott at 2000 rad/s: {:?}", near.iter().map(|m| (m.frequency_hz, m.direction)).collect::<Vec<_>>());
    assert_eq!(near.len(), 2, "modes: {modes:?}");
    assert!(near.iter().any(|m| m.direction == Whirl::Forward));
    assert!(near.iter().any(|m| m.direction == Whirl::Backward));
}

/// Roots ω > 0 of (k11 − mω²)(k22 − I_d ω² + s·I_p Ω ω) − k12² = 0, s = +1 forward,
/// −1 backward (circular whirl of a disk on a cantilever tip, slope vector (Γ, −β)).
fn cantilever_roots(k: [f64; 3], m: f64, id: f64, ip: f64, omega: f64, s: f64) -> Vec<f64> {
    let p = |w: f64| (k[0] - m * w * w) * (k[1] - id * w * w + s * ip * omega * w) - k[2] * k[2];
    let mut roots = vec![];
    let (mut a, n) = (1e-3, 200_000);
    let wmax = 50.0 * ((k[0] / m).sqrt() + (k[1] / id).sqrt());
    let h = (wmax / a).powf(1.0 / n as f64);
    for _ in 0..n {
        let b = a * h;
        if p(a).signum() != p(b).signum() {
            let (mut lo, mut hi) = (a, b);
            for _ in 0..100 {
                let mid = 0.5 * (lo + hi);
                if p(lo).signum() == p(mid).signum() { lo = mid } else { hi = mid }
            }
            roots.push(0.5 * (lo + hi));
        }
        a = b;
    }
    roots
}

/// (4) Gyroscopic splitting: rigid disk at the tip of a (nearly massless, 1e-8 of the
/// disk) clamped Euler–Bernoulli cantilever, one element. Whirl frequencies from the
/// state-space Schur form vs the 2-DOF closed form (above) at Ω = 0…3000 rad/s,
/// tolerance 1e-5 relative; forward frequencies must rise and backward fall with Ω.
#[test]
fn gyroscopic_splitting_cantilever_disk() {
    let (l, d) = (0.3, 0.02);
    let (m, id, ip) = (5.0, 0.02, 0.04);
    let (_, a_rho1) = ei_rhoa(d, 1.0);
    let rho = 1e-8 * m / (a_rho1 * l);
    let disk = DiskSpec { position_m: l, mass_kg: m, polar_inertia_kg_m2: ip, diametral_inertia_kg_m2: id };
    let r = Rotor::new(spec(vec![section(l, d, rho, false, 1)], vec![disk])).unwrap();
    let sup = Supports { bearings: vec![], fixed_dofs: (0..4).collect() };
    let (ei, _) = ei_rhoa(d, RHO);
    let k = [12.0 * ei / l.powi(3), 4.0 * ei / l, -6.0 * ei / (l * l)];
    let mut prev: Option<(Vec<f64>, Vec<f64>)> = None;
    for omega in [0.0, 500.0, 1000.0, 2000.0, 3000.0] {
        let modes = r.whirl_modes(&sup, omega).unwrap();
        let hz = |v: Vec<f64>| v.into_iter().map(|w| w / (2.0 * PI)).collect::<Vec<_>>();
        let fwd_cf = hz(cantilever_roots(k, m, id, ip, omega, 1.0));
        let bwd_cf = hz(cantilever_roots(k, m, id, ip, omega, -1.0));
        assert_eq!(modes.len(), 4);
        let (fwd, bwd): (Vec<f64>, Vec<f64>) = if omega == 0.0 {
            // degenerate pairs: whirl sense undefined, take them in order
            let f: Vec<f64> = modes.iter().map(|m| m.frequency_hz).collect();
            (vec![f[0], f[2]], vec![f[1], f[3]])
        } else {
            (modes.iter().filter(|m| m.direction == Whirl::Forward).map(|m| m.frequency_hz).collect(), modes.iter().filter(|m| m.direction == Whirl::Backward).map(|m| m.frequency_hz).collect())
        };
        println!("Ω = {omega:6.0} rad/s: forward FE {fwd:.4?} CF {fwd_cf:.4?} | backward FE {bwd:.4?} CF {bwd_cf:.4?}");
        assert_eq!(fwd.len(), 2);
        assert_eq!(bwd.len(), 2);
        for (a, b) in fwd.iter().zip(&fwd_cf).chain(bwd.iter().zip(&bwd_cf)) {
            assert!(((a - b) / b).abs() < 1e-5, "{a} vs {b}");
        }
        if let Some((pf, pb)) = &prev {
            for i in 0..2 {
                assert!(fwd[i] > pf[i], "forward must rise");
                assert!(bwd[i] < pb[i], "backward must fall");
            }
        }
        prev = Some((fwd, bwd));
    }
}

fn sym_err(a: &DMatrix<f64>) -> f64 {
    (a - a.transpose()).norm() / a.norm().max(f64::MIN_POSITIVE)
}
fn skew_err(a: &DMatrix<f64>) -> f64 {
    (a + a.transpose()).norm() / a.norm().max(f64::MIN_POSITIVE)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// (5) For random section data (EB or Timoshenko, hollow or solid, with a random
    /// disk): M and K symmetric and G skew to 1e-13 (round-off of the assembly), M positive
    /// definite (Cholesky succeeds and λ_min(M) > 0), Jacobi-scaled K positive
    /// semidefinite with exactly the 4 rigid-body modes (|λ₁…λ₄| < 1e-12·λ_max — they are
    /// round-off, ~1e-16 — and λ₅ > 1e-12·λ_max; a slender section between stubby ones
    /// legitimately drives λ₅ down to ~1e-6·λ_max).
    #[test]
    fn matrices_symmetric_skew_positive(
        secs in prop::collection::vec(
            (0.01f64..0.5, 0.005f64..0.1, 0.0f64..0.8, 50e9f64..300e9, 1000.0f64..9000.0,
             prop::option::of(0.2f64..0.45), 1usize..4),
            1..4),
        disk in prop::option::of((0.01f64..10.0, 0.0f64..0.1, 0.0f64..0.1)),
    ) {
        let sections: Vec<ShaftSection> = secs.iter().map(|&(l, d, ri, e, rho, nu, n)| ShaftSection {
            length_m: l, outer_diameter_m: d, inner_diameter_m: ri * d, youngs_modulus_pa: e,
            density_kg_m3: rho, shear_modulus_pa: nu.map(|nu| e / (2.0 * (1.0 + nu))), elements: n,
        }).collect();
        let disks = disk.map(|(m, ip, id)| vec![DiskSpec {
            position_m: sections[0].length_m, mass_kg: m, polar_inertia_kg_m2: ip, diametral_inertia_kg_m2: id,
        }]).unwrap_or_default();
        let r = Rotor::new(spec(sections, disks)).unwrap();
        prop_assert!(sym_err(r.mass()) < 1e-13);
        prop_assert!(sym_err(r.stiffness()) < 1e-13);
        prop_assert!(skew_err(r.gyroscopic()) < 1e-13);
        prop_assert!(r.mass().clone().cholesky().is_some());
        let em = SymmetricEigen::new(r.mass().clone()).eigenvalues;
        prop_assert!(em.min() > 0.0, "λ_min(M) = {}", em.min());
        // Jacobi-scaled K (D^-½ K D^-½) so that N/m and N·m/rad entries are comparable.
        let k = r.stiffness();
        let dinv = nalgebra::DVector::from_iterator(k.nrows(), (0..k.nrows()).map(|i| 1.0 / k[(i, i)].sqrt()));
        let ks = DMatrix::from_fn(k.nrows(), k.ncols(), |i, j| dinv[i] * k[(i, j)] * dinv[j]);
        let ek = SymmetricEigen::new(ks).eigenvalues;
        let mut ek: Vec<f64> = ek.iter().copied().collect();
        ek.sort_by(|a, b| a.total_cmp(b));
        let kmax = ek[ek.len() - 1];
        prop_assert!(ek[0] >= -1e-12 * kmax);
        prop_assert!(ek[3] < 1e-12 * kmax && ek[4] > 1e-12 * kmax, "rigid modes {:?}", &ek[..5]);
    }
}

/// (6) The J1/J2 compressor crankshaft (assumed geometry, see
/// `RotorSpec::thesis_compressor`). J2 reports, with linearised bearings, first and
/// second bending frequencies ≈ 1050 Hz and 6810 Hz. Printed: free–free, supported with
/// isotropic bearings k = 1e6…1e9 N/m, the bearing stiffness that gives 1050 Hz, and
/// the whirl at 312 rad/s. Asserted: only that the first supported mode at the nominal
/// k = 5e7 N/m (short-bearing film stiffness at ε ≈ 0.7–0.8 under the tens-to-hundreds
/// of newtons of this compressor, 1e7…4e8 N/m) lies within a factor 2 of 1050 Hz — the
/// unpublished shaft diameter, rotor mass and position move it by that much; the second
/// frequency is not asserted (see the report in the test output).
#[test]
fn thesis_compressor_frequencies() {
    let r = Rotor::thesis_compressor();
    println!("compressor: {} nodes, {} DOF, mass {:.4} kg, bearings at nodes {:?}, crank DOFs {:?}", r.n_nodes(), r.ndof(), r.total_mass_kg(), r.bearing_nodes(), r.crank_dofs());
    let ff = r.natural_frequencies_hz(&Supports::free()).unwrap();
    println!("free-free (Hz): {:.1?}", &ff[..12]);
    let supported = |k: f64| Supports { bearings: r.bearing_nodes().iter().map(|&n| LinearBearing::isotropic(n, k, 0.0)).collect(), fixed_dofs: vec![] };
    for k in [1e6, 1e7, 5e7, 1e8, 4e8, 1e9, 1e11] {
        let f = r.natural_frequencies_hz(&supported(k)).unwrap();
        println!("k = {k:.0e} N/m: f (Hz) = {:.1?}", [f[0], f[2], f[4], f[6]]);
    }
    // bisection for k giving f1 = 1050 Hz
    let (mut lo, mut hi) = (1e5f64.ln(), 1e12f64.ln());
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        let f = r.natural_frequencies_hz(&supported(mid.exp())).unwrap();
        if f[0] < 1050.0 { lo = mid } else { hi = mid }
    }
    let k1050 = (0.5 * (lo + hi)).exp();
    let f = r.natural_frequencies_hz(&supported(k1050)).unwrap();
    println!("k for f1 = 1050 Hz: {k1050:.3e} N/m → f = {:.1?} Hz (J2: 1050, 6810)", [f[0], f[2], f[4]]);
    let modes = r.whirl_modes(&supported(5e7), THESIS_SPEED_RAD_S).unwrap();
    println!("whirl at 312 rad/s, k = 5e7 N/m: {:?}", modes.iter().take(6).map(|m| (format!("{:.1}", m.frequency_hz), m.direction)).collect::<Vec<_>>());

    // Isotropic supports → circular whirl: the first two pairs are each one forward and
    // one backward mode, and the gyroscopic rotor-tilt pair splits (forward above).
    for pair in modes[..4].chunks(2) {
        let f = pair.iter().find(|m| m.direction == Whirl::Forward).expect("forward mode");
        let b = pair.iter().find(|m| m.direction == Whirl::Backward).expect("backward mode");
        assert!(f.frequency_hz >= b.frequency_hz);
    }

    // Variant: the motor rotor as a point mass (its I_x, I_y, I_z left to the MBD side).
    let mut s = RotorSpec::thesis_compressor();
    s.disks[0].diametral_inertia_kg_m2 = 0.0;
    s.disks[0].polar_inertia_kg_m2 = 0.0;
    let rp = Rotor::new(s).unwrap();
    for k in [5e7, 7e7, 1.2e8] {
        let sup = Supports { bearings: rp.bearing_nodes().iter().map(|&n| LinearBearing::isotropic(n, k, 0.0)).collect(), fixed_dofs: vec![] };
        let f = rp.natural_frequencies_hz(&sup).unwrap();
        println!("point-mass rotor, k = {k:.1e} N/m: f (Hz) = {:.1?} (J2: 1050, 6810)", [f[0], f[2], f[4]]);
    }

    // J2's own mesh density: 4 elements (crank–upper bearing–rotor–lower bearing–end).
    let mut s4 = RotorSpec::thesis_compressor();
    for sec in &mut s4.sections {
        sec.elements = 1;
    }
    let r4 = Rotor::new(s4).unwrap();
    let sup4 = Supports { bearings: r4.bearing_nodes().iter().map(|&n| LinearBearing::isotropic(n, 5e7, 0.0)).collect(), fixed_dofs: vec![] };
    let f4 = r4.natural_frequencies_hz(&sup4).unwrap();
    println!("4 elements, k = 5e7 N/m: f (Hz) = {:.1?}", [f4[0], f4[2], f4[4]]);

    let f_nom = r.natural_frequencies_hz(&supported(5e7)).unwrap();
    assert!(f_nom[0] > 525.0 && f_nom[0] < 2100.0, "f1 = {}", f_nom[0]);
}
