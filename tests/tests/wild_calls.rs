//! Every generated instance, called through its flat [`Controller`] interface with arguments
//! from anywhere: NaN, infinities, huge values, obstacles on top of the robot, empty and full
//! run-time arrays, contradictory run-time limits. Each call returns a typed error or a
//! finite input within the hard bounds; after an error the next good call answers exactly as
//! the controller would have without the bad call (for a fresh controller: as a fresh one).

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::marker::PhantomData;

use mpc_generated::asr_replanner::AsrReplanner;
use mpc_generated::asr_tracker::{AsrTracker, AsrTrackerUnrolled};
use mpc_generated::asr_tracker_rti::AsrTrackerRti;
use mpc_generated::bicycle::Bicycle;
use mpc_generated::cartpole::Cartpole;
use mpc_generated::cartpole_lqr::CartpoleLqr;
use mpc_generated::diff_drive::DiffDrive;
use mpc_generated::docking_cart::DockingCartLooped;
use mpc_generated::double_integrator::DoubleIntegrator;
use mpc_generated::drifting_unicycle::DriftingUnicycle;
use mpc_generated::economic_unicycle::EconomicUnicycleLooped;
use mpc_generated::fenced_cart::FencedCart;
use mpc_generated::fenced_unicycle::FencedUnicycle;
use mpc_generated::heating::Heating;
use mpc_generated::mass_spring::{MassSpring, MassSpringExact, MassSpringPerHorizon};
use mpc_generated::mass_spring_damper::MassSpringDamper;
use mpc_generated::obstacle_unicycle::ObstacleUnicycle;
use mpc_generated::parking_unicycle::ParkingUnicycle;
use mpc_generated::quadrotor::Quadrotor;
use mpc_generated::rate_limited::RateLimited;
use mpc_generated::soft_circle::{SoftCircle, SoftCircleExact, SoftCirclePerHorizon};
use mpc_generated::unicycle::{Unicycle, UnicycleBlocked, UnicycleLooped};
use mpc_generated::vessel::Vessel;
use mpc_generated::windy_cart::WindyCart;
use mpc_runtime::Real;
use mpc_runtime::mpc::{
    Arguments, Controller, Description, Limit, Model, Outcome, Quantity, SolveError,
};
use proptest::prelude::*;
use proptest::test_runner::TestRunner;

use crate::config;

/// One call's arguments, owned and flat, in `f64` (converted to the instance's type).
#[derive(Clone, Debug)]
struct Call {
    state: Vec<f64>,
    track: Vec<f64>,
    input_reference: Vec<f64>,
    previous_input: Vec<f64>,
    params: Vec<f64>,
    arrays: Vec<Vec<f64>>,
}

/// The sizes of an instance's flat arguments.
struct Shape {
    states: usize,
    track: usize,
    inputs: usize,
    params: usize,
    /// Capacity and fields per run-time array.
    arrays: Vec<(usize, usize)>,
    moves: usize,
    decision: usize,
}

impl Shape {
    fn of(d: &Description) -> Self {
        Shape {
            states: d.states.len(),
            track: d.prediction * d.reference.len(),
            inputs: d.inputs.len(),
            params: d.flat_params(),
            arrays: d.arrays.iter().map(|a| (a.1, a.2.len())).collect(),
            moves: d.control,
            decision: d.control * d.inputs.len() + d.slacks(),
        }
    }

    /// How many scalars precede the arrays in a draw.
    fn scalars(&self) -> usize {
        self.states + self.track + 2 * self.inputs + self.params
    }
}

/// The hard limits `(lower, upper)` on `q` for `params`, where declared.
fn hard_limits(d: &Description, q: Quantity, params: &[f64]) -> (Option<f64>, Option<f64>) {
    let mut out = (None, None);
    for b in d
        .bounds
        .iter()
        .filter(|b| b.quantity == q && b.soft.is_none())
    {
        out.0 = out.0.or(b.lower.value(params));
        out.1 = out.1.or(b.upper.value(params));
    }
    out
}

/// A call every instance should solve: a small state and reference, the previous input in
/// the middle of the box, every run-time parameter 0.5, one obstacle-like entry per array
/// away from the robot.
fn good_call(d: &Description, shape: &Shape) -> Call {
    let params = vec![0.5; shape.params];
    let previous_input = (0..shape.inputs)
        .map(|i| match hard_limits(d, Quantity::Input(i), &params) {
            (Some(l), Some(u)) => 0.5 * (l + u),
            (Some(l), None) => l,
            (None, Some(u)) => u,
            (None, None) => 0.0,
        })
        .collect();
    Call {
        state: vec![0.1; shape.states],
        track: vec![0.2; shape.track],
        input_reference: vec![0.0; shape.inputs],
        previous_input,
        params,
        arrays: shape
            .arrays
            .iter()
            .map(|&(_, fields)| (0..fields).map(|f| if f < 2 { 1.0 } else { 0.2 }).collect())
            .collect(),
    }
}

/// A number from anywhere: ordinary, huge, tiny, zero, infinite or NaN.
fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        2 => -3.0..3.0f64,
        2 => prop::num::f64::ANY,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(-1e300),
        1 => Just(1e150),
        1 => Just(0.0),
        1 => Just(f64::MIN_POSITIVE),
    ]
}

/// A raw draw: ordinary values everywhere, a few of them replaced by wild ones, all scaled
/// by a factor that is sometimes huge; per array an entry count (none, all, or any) and per
/// entry whether it sits on the robot's position (its first two fields the first two states).
type Draw = (Vec<f64>, Vec<(usize, f64)>, f64, Vec<usize>, Vec<bool>);

fn draws(shape: &Shape) -> impl Strategy<Value = Vec<Draw>> + use<> {
    let scalars = shape.scalars();
    let values = scalars + shape.arrays.iter().map(|(c, f)| c * f).sum::<usize>();
    let entries = shape.arrays.iter().map(|(c, _)| c).sum::<usize>();
    let lens: Vec<BoxedStrategy<usize>> = shape
        .arrays
        .iter()
        .map(|&(cap, _)| prop_oneof![Just(0), Just(cap), 0..=cap].boxed())
        .collect();
    let one = (
        prop::collection::vec(-3.0..3.0f64, values),
        prop::collection::vec((0..values, wild()), 0..4),
        prop_oneof![8 => Just(1.0), 1 => Just(1e6), 1 => Just(1e15)],
        lens,
        prop::collection::vec(any::<bool>(), entries),
    );
    prop::collection::vec(one, 1..=4)
}

fn call_from(shape: &Shape, (mut v, wild, scale, lens, on_robot): Draw) -> Call {
    for x in &mut v {
        *x *= scale;
    }
    for (k, x) in wild {
        v[k] = x;
    }
    let mut rest = v.split_off(shape.scalars());
    let take = |v: &mut Vec<f64>, n: usize| -> Vec<f64> {
        let tail = v.split_off(n);
        std::mem::replace(v, tail)
    };
    let state = take(&mut v, shape.states);
    let track = take(&mut v, shape.track);
    let input_reference = take(&mut v, shape.inputs);
    let previous_input = take(&mut v, shape.inputs);
    let params = v;
    let mut entry = 0;
    let mut arrays = Vec::new();
    for (&(cap, fields), &len) in shape.arrays.iter().zip(&lens) {
        let mut values = take(&mut rest, cap * fields);
        for e in 0..cap {
            if on_robot[entry + e] && fields >= 2 && state.len() >= 2 {
                values[e * fields] = state[0];
                values[e * fields + 1] = state[1];
            }
        }
        entry += cap;
        values.truncate(len * fields);
        arrays.push(values);
    }
    Call {
        state,
        track,
        input_reference,
        previous_input,
        params,
        arrays,
    }
}

/// What one call returned: the outcome (debug-printed, so NaN compares equal to NaN) and the
/// decision's bits.
type Answer = Result<(String, Vec<u64>), SolveError>;

fn solve<T: Real, C: Controller<T>>(c: &mut C, call: &Call, decision: usize) -> (Answer, Vec<T>) {
    let cast = |v: &[f64]| v.iter().map(|x| T::from_f64(*x)).collect::<Vec<T>>();
    let arrays: Vec<Vec<T>> = call.arrays.iter().map(|a| cast(a)).collect();
    let slices: Vec<&[T]> = arrays.iter().map(Vec::as_slice).collect();
    let (state, track) = (cast(&call.state), cast(&call.track));
    let (input_reference, previous_input) =
        (cast(&call.input_reference), cast(&call.previous_input));
    let params = cast(&call.params);
    let args = Arguments {
        state: &state,
        track: &track,
        input_reference: &input_reference,
        previous_input: &previous_input,
        params: &params,
        arrays: &slices,
    };
    let mut z = vec![T::ZERO; decision];
    let answer = c.solve_flat(&args, &mut z).map(|o: Outcome<T>| {
        let bits = z.iter().map(|x| x.to_f64().to_bits()).collect();
        (format!("{o:?}"), bits)
    });
    (answer, z)
}

/// Checks an answer: the decision finite, the moves within the hard input box and the hard
/// increment bounds (the box exactly, the increments to `tol` relative).
fn check_answer<T: Real>(
    d: &Description,
    shape: &Shape,
    call: &Call,
    z: &[T],
    tol: f64,
) -> Result<(), String> {
    let z: Vec<f64> = z.iter().map(|x| x.to_f64()).collect();
    if let Some(k) = z.iter().position(|x| !x.is_finite()) {
        return Err(format!("decision[{k}] = {}", z[k]));
    }
    let nu = shape.inputs;
    // The limits as the instance sees them (in its own precision).
    let params: Vec<f64> = call
        .params
        .iter()
        .map(|p| T::from_f64(*p).to_f64())
        .collect();
    let prev: Vec<f64> = call
        .previous_input
        .iter()
        .map(|p| T::from_f64(*p).to_f64())
        .collect();
    let own = |l: Option<f64>| l.map(|l| T::from_f64(l).to_f64());
    for j in 0..shape.moves {
        for i in 0..nu {
            let u = z[j * nu + i];
            let (lo, hi) = hard_limits(d, Quantity::Input(i), &params);
            let (lo, hi) = (own(lo), own(hi));
            if lo.is_some_and(|l| u < l) || hi.is_some_and(|h| u > h) {
                return Err(format!("move {j} input {i} = {u} outside {lo:?}..{hi:?}"));
            }
            let (lo, hi) = match (j, hard_limits(d, Quantity::MoveRate(i), &params)) {
                // `between moves`: the first move is free of the previous input.
                (0, _) | (_, (None, None)) => hard_limits(d, Quantity::InputRate(i), &params),
                (_, limits) => limits,
            };
            let before = if j == 0 { prev[i] } else { z[(j - 1) * nu + i] };
            let du = u - before;
            let slack = tol * (1.0 + u.abs() + before.abs());
            if lo.is_some_and(|l| du < l - slack) || hi.is_some_and(|h| du > h + slack) {
                return Err(format!(
                    "move {j} increment {i} = {du} outside {lo:?}..{hi:?}"
                ));
            }
        }
    }
    Ok(())
}

/// Tallies of one instance's wild calls.
#[derive(Default)]
struct Tally {
    calls: usize,
    solved: usize,
    errors: BTreeMap<String, usize>,
}

/// An instance seen generically: its name, and the checks over it.
trait Instance {
    fn name(&self) -> &'static str;
    /// `cases` cases of one to four wild calls each, from a fresh controller.
    fn wild_calls(&self, cases: u32) -> Result<Tally, String>;
    /// Every contradiction its run-time arguments can express: `(what, outcome)`.
    fn contradictions(&self) -> Vec<(String, Result<(), SolveError>)>;
    /// The good call's outcome on a fresh controller.
    fn good(&self) -> Answer;
}

struct Of<T, C>(&'static str, PhantomData<(T, C)>);

impl<T: Real, C: Controller<T> + Model + Default + Clone> Of<T, C> {
    fn shape() -> Shape {
        Shape::of(&C::DESCRIPTION)
    }

    fn tol() -> f64 {
        if size_of::<T>() == 4 { 1e-4 } else { 1e-7 }
    }
}

impl<T: Real, C: Controller<T> + Model + Default + Clone> Instance for Of<T, C> {
    fn name(&self) -> &'static str {
        self.0
    }

    fn good(&self) -> Answer {
        let shape = Self::shape();
        solve(
            &mut C::default(),
            &good_call(&C::DESCRIPTION, &shape),
            shape.decision,
        )
        .0
    }

    fn wild_calls(&self, cases: u32) -> Result<Tally, String> {
        let d = &C::DESCRIPTION;
        let shape = Self::shape();
        let good = good_call(d, &shape);
        let tally = RefCell::new(Tally::default());
        let mut runner = TestRunner::new(config::cases(cases));
        runner
            .run(&draws(&shape), |calls| {
                let mut c = C::default();
                for draw in calls {
                    let call = call_from(&shape, draw);
                    let before = c.clone();
                    let (answer, z) = solve(&mut c, &call, shape.decision);
                    let mut t = tally.borrow_mut();
                    t.calls += 1;
                    match answer {
                        Ok(_) => {
                            t.solved += 1;
                            check_answer(d, &shape, &call, &z, Self::tol())
                                .map_err(|e| TestCaseError::fail(format!("{call:?}: {e}")))?;
                        }
                        Err(e) => {
                            *t.errors.entry(format!("{e:?}")).or_default() += 1;
                            let mut untouched = before;
                            let expected = solve(&mut untouched, &good, shape.decision).0;
                            let got = solve(&mut c, &good, shape.decision).0;
                            prop_assert_eq!(
                                got,
                                expected,
                                "the good call after {:?} from {:?}",
                                e,
                                call
                            );
                        }
                    }
                }
                Ok(())
            })
            .map_err(|e| format!("{}: {e}", self.0))?;
        Ok(tally.into_inner())
    }

    fn contradictions(&self) -> Vec<(String, Result<(), SolveError>)> {
        let d = &C::DESCRIPTION;
        let shape = Self::shape();
        let good = good_call(d, &shape);
        let mut out = Vec::new();
        let mut attempt = |what: String, call: Call| {
            let (answer, z) = solve(&mut C::default(), &call, shape.decision);
            if answer.is_ok()
                && let Err(e) = check_answer(d, &shape, &call, &z, Self::tol())
            {
                panic!("{}: {what}: {e}", self.0);
            }
            out.push((what, answer.map(|_| ())));
        };
        for b in d.bounds {
            let kind = if b.soft.is_some() { "soft" } else { "hard" };
            // A run-time limit that crosses its other side: a lower limit above the upper.
            for (limit, other, lower) in [(b.lower, b.upper, true), (b.upper, b.lower, false)] {
                let Limit::Runtime { index, negated } = limit else {
                    continue;
                };
                // Solve `limit.value = crossing` for the parameter, unless the other side
                // moves with it (then a negative magnitude crosses them).
                let sides_share = matches!(other, Limit::Runtime { index: j, .. } if j == index);
                if sides_share && !lower {
                    continue;
                }
                let mut call = good.clone();
                let crossing = match other.value(&call.params) {
                    Some(o) if lower => o + 1.0,
                    Some(o) => o - 1.0,
                    None => continue,
                };
                call.params[index] = if sides_share {
                    -1.0
                } else if negated {
                    -crossing
                } else {
                    crossing
                };
                let side = if lower { "lower" } else { "upper" };
                let what = format!(
                    "{kind} {:?}: {side} limit `{}` = {}",
                    b.quantity, d.params[index], call.params[index]
                );
                attempt(what, call);
            }
            // A hard increment bound the previous input cannot meet: the previous input
            // far outside the box.
            if let (Quantity::InputRate(i), None) = (b.quantity, b.soft) {
                let params = good.params.clone();
                if let (_, Some(hi)) = hard_limits(d, Quantity::Input(i), &params) {
                    let mut call = good.clone();
                    let reach = b.upper.value(&params).unwrap_or(0.0).abs();
                    call.previous_input[i] = hi + 10.0 * (1.0 + reach);
                    let what = format!(
                        "hard {:?}: previous input {} far above the box",
                        b.quantity, call.previous_input[i]
                    );
                    attempt(what, call);
                }
            }
            // A soft state bound the measured state is far outside of (where no hard bound
            // on states or outputs makes that state infeasible anyway).
            let hard_predicted = d.bounds.iter().any(|b| {
                b.soft.is_none() && matches!(b.quantity, Quantity::State(_) | Quantity::Output(_))
            });
            if let (Quantity::State(k), Some(_)) = (b.quantity, b.soft)
                && !hard_predicted
                && let Some(hi) = b.upper.value(&good.params)
            {
                let mut call = good.clone();
                call.state[k] = hi + 10.0 * (1.0 + hi.abs());
                let what = format!("soft {:?}: state {} far above", b.quantity, call.state[k]);
                attempt(what, call);
            }
        }
        out
    }
}

fn instances() -> Vec<Box<dyn Instance>> {
    fn of<T: Real + 'static, C: Controller<T> + Model + Default + Clone + 'static>(
        name: &'static str,
    ) -> Box<dyn Instance> {
        Box::new(Of::<T, C>(name, PhantomData))
    }
    vec![
        of::<f64, AsrReplanner>("asr_replanner"),
        of::<f64, AsrTrackerRti>("asr_tracker_rti"),
        of::<f64, AsrTracker>("asr_tracker"),
        of::<f64, AsrTrackerUnrolled>("asr_tracker_unrolled"),
        of::<f64, Bicycle>("bicycle"),
        of::<f64, Cartpole>("cartpole"),
        of::<f64, CartpoleLqr>("cartpole_lqr"),
        of::<f64, DiffDrive>("diff_drive"),
        of::<f32, DiffDrive<f32>>("diff_drive_f32"),
        of::<f64, DockingCartLooped>("docking_cart_looped"),
        of::<f64, DoubleIntegrator>("double_integrator"),
        of::<f64, DriftingUnicycle>("drifting_unicycle"),
        of::<f64, EconomicUnicycleLooped>("economic_unicycle_looped"),
        of::<f64, FencedCart>("fenced_cart"),
        of::<f64, FencedUnicycle>("fenced_unicycle"),
        of::<f64, Heating>("heating"),
        of::<f64, MassSpring>("mass_spring"),
        of::<f64, MassSpringExact>("mass_spring_exact"),
        of::<f64, MassSpringPerHorizon>("mass_spring_per_horizon"),
        of::<f64, MassSpringDamper>("mass_spring_damper"),
        of::<f64, ObstacleUnicycle>("obstacle_unicycle"),
        of::<f64, ParkingUnicycle>("parking_unicycle"),
        of::<f64, Quadrotor>("quadrotor"),
        of::<f64, RateLimited>("rate_limited"),
        of::<f64, SoftCircle>("soft_circle"),
        of::<f64, SoftCircleExact>("soft_circle_exact"),
        of::<f64, SoftCirclePerHorizon>("soft_circle_per_horizon"),
        of::<f64, Unicycle>("unicycle"),
        of::<f64, UnicycleLooped>("unicycle_looped"),
        of::<f64, UnicycleBlocked>("unicycle_blocked"),
        of::<f64, Vessel>("vessel"),
        of::<f64, WindyCart>("windy_cart"),
    ]
}

/// Cases per instance: with one to four calls a case, about 6,000 calls per instance and
/// over 100,000 in all.
const CASES: u32 = 2_500;

#[test]
fn wild_calls_return_an_error_or_a_valid_input_and_corrupt_nothing() {
    // The error kinds, as the table's columns.
    const KINDS: [&str; 10] = [
        "NonFinite(State)",
        "NonFinite(Reference)",
        "NonFinite(PreviousInput)",
        "NonFinite(Params)",
        "ModelNonFinite",
        "Infeasible",
        "NotConvex",
        "QpNonFinite",
        "Inaccurate",
        "Dimensions",
    ];
    let row = |name: &str, t: &Tally| {
        let counts: Vec<String> = KINDS
            .iter()
            .map(|k| t.errors.get(*k).copied().unwrap_or(0).to_string())
            .collect();
        println!(
            "| {name} | {} | {} | {} |",
            t.calls,
            t.solved,
            counts.join(" | ")
        );
        assert!(
            t.errors.keys().all(|k| KINDS.contains(&k.as_str())),
            "{:?}",
            t.errors
        );
    };
    let mut total = Tally::default();
    let mut failures = Vec::new();
    println!("| instance | calls | solved | {} |", KINDS.join(" | "));
    println!("|{}", " --- |".repeat(KINDS.len() + 3));
    for instance in instances() {
        assert_eq!(
            instance.good().map(|_| ()),
            Ok(()),
            "{}: the good call",
            instance.name()
        );
        match instance.wild_calls(CASES) {
            Ok(t) => {
                row(instance.name(), &t);
                total.calls += t.calls;
                total.solved += t.solved;
                for (k, n) in t.errors {
                    *total.errors.entry(k).or_default() += n;
                }
            }
            Err(e) => failures.push(e),
        }
    }
    row("all", &total);
    assert!(failures.is_empty(), "{failures:#?}");
    assert!(total.calls >= 100_000, "{} calls", total.calls);
    // The draws reach the solvers, not only the argument checks.
    assert!(total.solved >= total.calls / 4, "{} solved", total.solved);
}

#[test]
fn contradictory_hard_constraints_are_infeasible_and_soft_ones_solve() {
    let mut hard = 0;
    let mut soft = 0;
    for instance in instances() {
        for (what, outcome) in instance.contradictions() {
            println!("{}: {what}: {outcome:?}", instance.name());
            if what.starts_with("hard") {
                hard += 1;
                assert_eq!(
                    outcome,
                    Err(SolveError::Infeasible),
                    "{}: {what}",
                    instance.name()
                );
            } else {
                soft += 1;
                assert_eq!(outcome, Ok(()), "{}: {what}", instance.name());
            }
        }
    }
    // Hard: mass_spring's force limit, rate_limited's increment limits and previous
    // inputs, the previous inputs of both ASR tracker sketches, the bicycle and both
    // differential drives. Soft: the run-time speed limits and the states far out.
    assert!(hard >= 14, "{hard} hard contradictions tried");
    assert!(soft >= 15, "{soft} soft contradictions tried");
}
