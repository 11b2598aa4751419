//! The controller's methods, each handing its work to the runtime's driver or to the
//! kernels, their docs (which say what the mode does), and `impl Controller` on flat slices.

use proc_macro2::TokenStream;
use quote::{format_ident, quote};

use super::solver::Names;
use crate::condense::Layout;
use crate::model::{Mode, Model, WarmStart};

/// The controller's methods: each hands its work to the runtime's driver or to the
/// kernels.
pub(super) fn controller_methods(
    model: &Model,
    layout: &Layout,
    x: &Names,
    unroll: bool,
) -> TokenStream {
    let (name, kernels, kernels_trait) = (&x.name, &x.kernels, &x.kernels_trait);
    let (state, input, params, reference, step) =
        (&x.state, &x.input, &x.params, &x.reference, &x.step);
    let (nu, nc, nuc, n, m) = (x.nu, x.nc, x.nuc, x.n, x.m);
    let private = super::private();
    let args = x.arguments();
    let warm_start = super::warm_start(model.mode.warm_start());
    let solve_call = match model.mode {
        Mode::Sqp { max_iter, tol, .. } => quote! {
            self.solver.solve_sqp(
                &#private::SqpSettings { max_iter: #max_iter, tol: #tol, warm_start: #warm_start },
                state, reference, params,
            )
        },
        Mode::Qp => quote!(self.solver.solve_exact(state, reference, params)),
        Mode::Ltv { .. } | Mode::Rti { .. } => {
            quote!(self.solver.solve_once(#warm_start, state, reference, params))
        }
    };
    let docs = Docs::new(model, layout, unroll);
    let (solve_doc, start_doc, set_moves_doc) = (&docs.solve, &docs.start, &docs.set_moves);
    let np = x.np;
    let shooting = layout.multiple_shooting.then(|| {
        quote! {
            /// The states the next solve linearises at (multiple shooting): the last answer's
            /// predicted states taken as its moves are, or what [`Self::set_start_states`]
            /// set; `None` when it will simulate them (before the first solve, after
            /// [`Self::reset`] or [`Self::set_moves`]).
            pub fn start_states(&self) -> Option<[#state<T>; #np]> {
                self.solver.start_states().map(|s| s.map(#state::from_array))
            }

            /// Sets the states `x_1 .. x_Np` the next solve linearises at (multiple
            /// shooting), after [`Self::set_moves`] if both are set: the defects they leave
            /// with the start moves are the QP's to close. A non-finite state is
            /// `Err(NonFinite(State))` and sets nothing.
            pub fn set_start_states(&mut self, states: &[#state<T>; #np]) -> Result<(), ::mpc_runtime::mpc::SolveError> {
                let states = states.map(|s| s.to_array());
                if !states.as_flattened().iter().all(|v| ::mpc_runtime::Real::is_finite(*v)) {
                    return Err(::mpc_runtime::mpc::SolveError::NonFinite(::mpc_runtime::mpc::Argument::State));
                }
                self.solver.set_start_states(Some(states));
                Ok(())
            }
        }
    });
    quote! {
        impl<T: ::mpc_runtime::Real + ::mpc_runtime::Scalar> #name<T> {
            /// Forgets the previous solution: the next solve starts cold, from zero moves.
            pub fn reset(&mut self) {
                self.solver.reset();
            }

            /// The moves of the last successful solve.
            pub fn moves(&self) -> [#input<T>; #nc] {
                self.solver.moves().map(#input::from_array)
            }

            #[doc = #start_doc]
            pub fn start_moves(&self) -> [#input<T>; #nc] {
                self.solver.start_moves().map(#input::from_array)
            }

            #[doc = #set_moves_doc]
            pub fn set_moves(&mut self, moves: &[#input<T>; #nc]) {
                self.solver.set_start(moves.map(|m| m.to_array()));
            }

            /// The QP of the last linearisation (the tests compare it with the witness's); after
            /// an SQP step on a reused Hessian, that Hessian with the gradient where it ended.
            pub fn qp(&self) -> &::mpc_runtime::qp::QpProblem<T, #n, #m> {
                self.solver.qp()
            }

            /// The QP a solve would build at `moves`: the model linearised and condensed along
            /// them, in the moves themselves (to inspect the local model; the SQP's last QP is
            /// at the iterate before its answer when it stopped on the gradient alone).
            /// Changes the linearisation, not the moves or the warm start.
            pub fn qp_at(&mut self, state: &#state<T>, moves: &[[T; #nu]; #nc], reference: &#reference<T>, params: &#params<T>) -> Result<&::mpc_runtime::qp::QpProblem<T, #n, #m>, ::mpc_runtime::mpc::SolveError> {
                self.solver.qp_at(moves, state, reference, params)
            }

            /// The objective of `moves` from `state`: the cost of the declared problem with
            /// the model simulated, the soft bounds' slacks at their smallest (the
            /// violations), and the penalties summed over their arrays' entries.
            pub fn objective(state: &#state<T>, moves: &[[T; #nu]; #nc], reference: &#reference<T>, params: &#params<T>) -> T {
                <#kernels<T> as #kernels_trait>::predict(moves, state, reference, params).0
            }

            /// The gradient of [`Self::objective`] in the moves (flat, move by move), exact
            /// where the objective is differentiable (a soft bound exactly at its limit takes
            /// the side without its slack), by the adjoint: one pass simulating `moves` with
            /// the step's Jacobians (no Hessian, no condensing), one sweeping the cost's
            /// gradient back. Overwrites the controller's linearisation (not its moves).
            pub fn objective_gradient(&mut self, state: &#state<T>, moves: &[[T; #nu]; #nc], reference: &#reference<T>, params: &#params<T>) -> Result<[T; #nuc], ::mpc_runtime::mpc::SolveError> {
                <#kernels<T> as #kernels_trait>::check(state, reference, params)?;
                let (_, grad) = <#kernels<T> as #kernels_trait>::value_and_gradient(&mut self.solver.kernels, moves, state, reference, params)?;
                let mut flat = [<T as ::mpc_runtime::Real>::ZERO; #nuc];
                flat.copy_from_slice(grad.as_flattened());
                Ok(flat)
            }

            /// The scaled KKT residual of the last answer's moves with its QP's multipliers
            /// (the step's `kkt_residual` is that of the point the solve last linearised
            /// at, which a one-QP solve does not move to): one linearisation and condensing
            /// ([`Self::GENERATED_OPERATIONS`]). Changes the linearisation, not the moves or
            /// the warm start.
            pub fn answer_residual(&mut self, #args) -> Result<T, ::mpc_runtime::mpc::SolveError> {
                self.solver.answer_residual(state, reference, params)
            }

            #shooting

            #[doc = #solve_doc]
            pub fn solve(&mut self, #args) -> Result<#step<T>, ::mpc_runtime::mpc::SolveError> {
                #solve_call.map(#private::step)
            }
        }
    }
}

/// The controller's method docs, which say what its mode does.
struct Docs {
    solve: String,
    start: String,
    set_moves: String,
}

impl Docs {
    fn new(model: &Model, layout: &Layout, unroll: bool) -> Docs {
        let (nominal, taken) = match model.mode.warm_start() {
            WarmStart::Shift => (
                "the previous plan moved on by one stage",
                "moved on by one stage (and blocked again)",
            ),
            WarmStart::Previous => ("the previous moves as they were", "as they were"),
        };
        let (start, set_moves) = if model.mode == Mode::Qp {
            (
                "The moves the next solve would start from (a linear model's solve does not use \
                 them): the last answer's, or what [`Self::set_moves`] set."
                    .to_string(),
                "Sets the moves the next solve starts from (a linear model's solve does not use \
                 them)."
                    .to_string(),
            )
        } else {
            (
                format!(
                    "The moves the next solve starts from: the last answer's moves {taken}, or \
                     exactly what [`Self::set_moves`] set since."
                ),
                "Sets exactly the moves the next solve starts from (its nominal moves: the \
                 linearisation point, or the SQP's first iterate)."
                    .to_string(),
            )
        };
        let how = match model.mode {
            Mode::Qp => {
                "solves the QP of the linear model, which is the problem (status `Converged`)"
                    .to_string()
            }
            Mode::Ltv { .. } | Mode::Rti { .. } if layout.multiple_shooting => format!(
                "linearises the model at {nominal} and at the states kept from the last answer (multiple shooting: its QP's predicted states, shifted as its moves are; the first solve, and the first after [`Self::set_moves`] or [`Self::reset`], simulates them), condenses with the defects between those states as offsets and solves one QP, and takes its answer: one real-time iteration (status `OneIteration`, the residual the linearisation point's, at least its largest defect; [`Self::answer_residual`] measures the answer's)"
            ),
            Mode::Ltv { .. } | Mode::Rti { .. } => format!(
                "linearises the model along the trajectory simulated under {nominal}, condenses and solves one QP, and takes its answer: one real-time iteration (status `OneIteration`, the residual the linearisation point's; [`Self::answer_residual`] measures the answer's)"
            ),
            Mode::Sqp { max_iter, .. } if layout.multiple_shooting => format!(
                "runs up to {max_iter} SQP iterations from {nominal} and the states kept from the last answer (multiple shooting: its predicted states, shifted as its moves are; the first solve, and the first after [`Self::set_moves`] or [`Self::reset`], simulates them): each linearises at the current moves and states (Gauss-Newton Hessian for the squares, clipped Hessians for the penalties), condenses with the defects between the states as offsets, solves the QP and takes its step whole, the states becoming its prediction (no line search); it stops (status `Converged`) when the KKT residual, relative to the largest of the stage terms' gradient, the move terms' and the constraints' force, and the largest defect are below the tolerance, or when a QP's step vanishes relative to the moves with the defects within it; an answer that did not converge gives its moves' simulation as its states"
            ),
            Mode::Sqp { max_iter, .. } => format!(
                "runs up to {max_iter} SQP iterations from {nominal}: each linearises along the current moves ({}), solves the condensed QP, and backtracks along its step until the objective decreases enough; it stops (status `Converged`) when the KKT residual, relative to the largest of the stage terms' gradient, the move terms' and the constraints' force, is below the tolerance, or when a QP's step vanishes relative to the moves",
                if layout.exact_hessian {
                    "the exact Hessian of the objective in the moves, the model's curvature carried by second-order sensitivities, its eigenvalues floored so the QP stays convex"
                } else {
                    "Gauss-Newton Hessian for the squares, clipped Hessians for the penalties"
                }
            ),
        };
        let loop_note = if unroll {
            "unrolled"
        } else {
            "looped over the stages"
        };
        Docs {
            solve: format!(
                "Solves one step: {how}. The condensing is {loop_note}; each QP starts warm from \
                 the previous working set. Allocates nothing and never panics: an unusable \
                 argument or outcome is an `Err`, and leaves the controller as it was."
            ),
            start,
            set_moves,
        }
    }
}

/// `impl Controller`: the controller on flat slices.
pub(super) fn flat_impl(model: &Model, layout: &Layout, x: &Names) -> TokenStream {
    let rt = quote!(::mpc_runtime);
    let real = quote!(::mpc_runtime::Real);
    let name = &x.name;
    let (state, input, params, reference) = (&x.state, &x.input, &x.params, &x.reference);
    let (ns, nu, np, nuc, n) = (x.ns, x.nu, x.np, x.nuc, x.n);
    let nr = layout.reference.len();
    let track_len = np * nr;
    let array_list: Vec<(syn::Ident, usize)> = model
        .arrays()
        .map(|(name, _, fields)| (name.clone(), fields.len()))
        .collect();
    let narrays = array_list.len();
    let arrays_len_check = if narrays == 0 {
        quote!(if !a.arrays.is_empty() { return Err(#rt::mpc::SolveError::Dimensions); })
    } else {
        quote!(if a.arrays.len() != #narrays { return Err(#rt::mpc::SolveError::Dimensions); })
    };
    let fill_arrays: TokenStream = array_list
        .iter()
        .enumerate()
        .map(|(k, (name, nf))| {
            let entry = format_ident!("{}{}Entry", model.name, crate::emit::records::camel(name));
            quote! {
                if !a.arrays[#k].len().is_multiple_of(#nf) {
                    return Err(#rt::mpc::SolveError::Dimensions);
                }
                params.#name.clear();
                for e in a.arrays[#k].chunks_exact(#nf) {
                    let entry = #entry::from_array(::core::array::from_fn(|i| e[i]));
                    if params.#name.push(entry).is_err() {
                        return Err(#rt::mpc::SolveError::Dimensions);
                    }
                }
            }
        })
        .collect();
    // The flat parameters: the scalars, then the values per stage, stage by stage.
    let nscalar = model.scalars().count();
    let staged: Vec<&syn::Ident> = model.staged().collect();
    let npar = nscalar + np * staged.len();
    let fill_staged = staged.iter().enumerate().map(|(s, name)| {
        let n = staged.len();
        quote!(params.#name = ::core::array::from_fn(|k| a.params[#nscalar + k * #n + #s]);)
    });
    let params_mut = if narrays > 0 || !staged.is_empty() {
        quote!(mut)
    } else {
        TokenStream::new()
    };
    let set_states = layout.multiple_shooting.then(|| {
        quote! {
            fn set_states_flat(&mut self, states: &[T]) -> Result<(), #rt::mpc::SolveError> {
                if states.len() != #np * #ns {
                    return Err(#rt::mpc::SolveError::Dimensions);
                }
                let states = ::core::array::from_fn(|k| #state::from_array(::core::array::from_fn(|i| states[k * #ns + i])));
                self.set_start_states(&states)
            }
        }
    });
    let flat = quote! {
        impl<T: #real + #rt::Scalar> #rt::mpc::Controller<T> for #name<T> {
            fn solve_flat(
                &mut self,
                a: &#rt::mpc::Arguments<'_, T>,
                decision: &mut [T],
            ) -> Result<#rt::mpc::Outcome<T>, #rt::mpc::SolveError> {
                let lengths = [
                    (a.state.len(), #ns),
                    (a.track.len(), #track_len),
                    (a.input_reference.len(), #nu),
                    (a.previous_input.len(), #nu),
                    (a.params.len(), #npar),
                    (decision.len(), #n),
                ];
                if lengths.iter().any(|(got, want)| got != want) {
                    return Err(#rt::mpc::SolveError::Dimensions);
                }
                let reference = #reference {
                    track: ::core::array::from_fn(|k| ::core::array::from_fn(|c| a.track[k * #nr + c])),
                    input: #input::from_array(::core::array::from_fn(|i| a.input_reference[i])),
                    previous_input: #input::from_array(::core::array::from_fn(|i| a.previous_input[i])),
                };
                let state = #state::from_array(::core::array::from_fn(|i| a.state[i]));
                let #params_mut params = #params::from_scalars(::core::array::from_fn(|i| a.params[i]));
                #( #fill_staged )*
                #arrays_len_check
                #fill_arrays
                let step = self.solve(&state, &reference, &params)?;
                for (j, m) in step.moves.iter().enumerate() {
                    for (i, v) in m.to_array().iter().enumerate() {
                        decision[j * #nu + i] = *v;
                    }
                }
                for (s, v) in step.slacks.iter().enumerate() {
                    decision[#nuc + s] = *v;
                }
                Ok(#rt::mpc::Outcome {
                    status: step.status,
                    iterations: step.iterations,
                    qp_iterations: step.qp_iterations,
                    kkt_residual: step.kkt_residual,
                    objective: step.objective,
                    step_length: step.step_length,
                })
            }

            fn input_flat(&self, input: &mut [T]) -> Result<(), #rt::mpc::SolveError> {
                if input.len() != #nu {
                    return Err(#rt::mpc::SolveError::Dimensions);
                }
                input.copy_from_slice(self.solver.input());
                Ok(())
            }

            fn set_moves_flat(&mut self, moves: &[T]) -> Result<(), #rt::mpc::SolveError> {
                if moves.len() != #nuc {
                    return Err(#rt::mpc::SolveError::Dimensions);
                }
                self.solver.set_start(::core::array::from_fn(|j| ::core::array::from_fn(|i| moves[j * #nu + i])));
                Ok(())
            }

            #set_states

            fn reset(&mut self) {
                #name::reset(self)
            }
        }
    };
    flat
}
