//! The controller: its kernels ([`kernels`]), their workspace, and the thin methods
//! ([`controller`]) that hand them to the runtime's driver
//! (`mpc_runtime::__private_X_Y_Z::Solver`, after the version), which holds the algorithms: the QP, the SQP, the warm
//! start, the answer.

use proc_macro2::TokenStream;
use quote::quote;

use super::condensing::condensing;
use super::controller::{controller_methods, flat_impl};
use super::costs::Costs;
use super::kernels::{ConstantFactor, KernelCode};
use super::type_name;
use crate::condense::{Condensed, Layout};
use crate::model::Model;

/// The controller's struct fields, its kernels' workspace type and its `impl` blocks.
pub struct Solver {
    /// Fields of the controller struct.
    pub fields: TokenStream,
    /// The kernels' workspace struct.
    pub types: TokenStream,
    /// `impl` blocks.
    pub items: TokenStream,
}

/// The names and sizes the controller's code uses throughout.
pub(super) struct Names {
    pub(super) name: syn::Ident,
    pub(super) kernels: syn::Ident,
    pub(super) state: syn::Ident,
    pub(super) input: syn::Ident,
    pub(super) params: syn::Ident,
    pub(super) reference: syn::Ident,
    pub(super) step: syn::Ident,
    /// The kernel trait with its sizes.
    pub(super) kernels_trait: TokenStream,
    pub(super) ns: usize,
    pub(super) nu: usize,
    pub(super) nc: usize,
    pub(super) np: usize,
    pub(super) nuc: usize,
    pub(super) n: usize,
    pub(super) m: usize,
}

impl Names {
    pub(super) fn new(model: &Model, layout: &Layout) -> Names {
        let private = super::private();
        let (nu, nc, n, m) = (layout.nu, layout.nc, layout.n(), layout.m());
        Names {
            name: model.name.clone(),
            kernels: type_name(model, "Kernels"),
            state: type_name(model, "State"),
            input: type_name(model, "Input"),
            params: type_name(model, "Params"),
            reference: type_name(model, "Reference"),
            step: type_name(model, "Step"),
            kernels_trait: quote!(#private::Kernels<T, #nu, #nc, #n, #m>),
            ns: layout.ns,
            nu,
            nc,
            np: layout.np,
            nuc: layout.nuc,
            n,
            m,
        }
    }

    /// `fn name(moves, state, reference, params)`'s arguments, after `moves`.
    pub(super) fn arguments(&self) -> TokenStream {
        let (state, reference, params) = (&self.state, &self.reference, &self.params);
        quote!(state: &#state<T>, reference: &#reference<T>, params: &#params<T>)
    }

    pub(super) fn moves(&self) -> TokenStream {
        let (nu, nc) = (self.nu, self.nc);
        quote!([[T; #nu]; #nc])
    }
}

/// The controller's fields and methods.
pub fn solver(model: &Model, c: &Condensed) -> Solver {
    let private = super::private();
    let (layout, f) = (&c.layout, &c.functions);
    let nuc = layout.nuc;
    let cond = condensing(layout, &c.condensing);
    let x = Names::new(model, layout);
    let costs = Costs::new(layout);
    let kernels = KernelCode {
        model,
        layout,
        f,
        x: &x,
        costs: &costs,
        cond: &cond,
        factor: match (&c.factor, &c.condensing.row_coefficients) {
            _ if cond.stagewise => ConstantFactor::PerSolve,
            (Some(_), _) => ConstantFactor::Emitted,
            (None, Some(_)) => ConstantFactor::AtConstruction,
            (None, None) => ConstantFactor::None,
        },
    };
    let (name, kernel_ty) = (&x.name, &x.kernels);
    let backend = if layout.slacks() > 0 {
        let (n, m) = (x.n, x.m);
        quote!(::mpc_runtime::qp::SoftQpSolver<T, #n, #nuc, #m>)
    } else {
        let (n, m) = (x.n, x.m);
        quote!(::mpc_runtime::qp::DenseQpSolver<T, #n, #m>)
    };
    let (nu, nc, n, m) = (x.nu, x.nc, x.n, x.m);
    let fields = quote! {
        solver: #private::Solver<T, #kernel_ty<T>, #backend, #nu, #nc, #nuc, #n, #m>,
    };
    let (types, kernel_items) = kernels.emit();
    let constants = controller_constants(model, c);
    let methods = controller_methods(model, layout, &x, c.condensing.is_unrolled());
    let flat = flat_impl(model, layout, &x);
    let items = quote! {
        #kernel_items
        #constants

        impl<T: ::mpc_runtime::Real + ::mpc_runtime::Scalar> Default for #name<T> {
            /// [`Self::BLANK`]: the controller's first solve prepares it.
            fn default() -> Self {
                Self::BLANK
            }
        }

        impl<T: ::mpc_runtime::Real + ::mpc_runtime::Scalar> #name<T> {
            /// The controller with its workspace all zero (all its bits), not yet prepared:
            /// what `new()` and `Default` return. Being a constant, it is built where the
            /// controller is kept, however large: a `static` (`Mutex::new(Name::BLANK)`, which
            /// then takes no space in the binary) or, in an optimised build, a `Box`
            /// (`Box::new(Name::new())`), not first on the stack.
            pub const BLANK: Self = Self { solver: #private::Solver::BLANK };

            /// Prepares the controller in place: the QP's constant entries and any constant
            /// factor of its Hessian, the QP solver's settings. A solve prepares the controller
            /// first; call this to take that work out of the first solve. Does nothing on a
            /// prepared controller.
            pub fn prepare(&mut self) {
                self.solver.prepare();
            }
        }

        #methods
        #flat
    };
    Solver {
        fields,
        types,
        items,
    }
}

/// The controller's constants: the operation counts, the form of the condensing and the
/// constant factor.
fn controller_constants(model: &Model, c: &Condensed) -> TokenStream {
    let (name, layout, unroll) = (&model.name, &c.layout, c.condensing.is_unrolled());
    let ops = &c.operations;
    let (generated_ops, gradient_ops, objective_ops) =
        (ops.linearization, ops.gradient, ops.objective);
    // `H` is block diagonal (the moves' block, then the slacks' diagonal), and so is
    // `L^-1`: its moves' block, and per soft side its stages' one diagonal value.
    let nuc = layout.nuc;
    let factor_const = c.factor.as_ref().map(|l_inv| {
        let rows = l_inv[..nuc].iter().map(|r| {
            let r = &r[..nuc];
            quote!([ #( #r ),* ])
        });
        let runs = layout.soft.iter().enumerate().map(|(s, side)| {
            let (v, slacks) = (nuc + layout.slack_base(s), side.slacks());
            let d = l_inv[v][v];
            quote!((#slacks, #d))
        });
        quote! {
            /// Rows of `L^-1` for the constant condensed Hessian `H = L L'`: the moves' block.
            const FACTOR: [[f64; #nuc]; #nuc] = [ #( #rows ),* ];
            /// The slacks' diagonal of `L^-1`: per soft side, its stages and their value.
            const SLACK_FACTOR: &[(usize, f64)] = &[ #( #runs ),* ];
        }
    });
    let feedback_gain = model.feedback.as_ref().map(|law| {
        let (ns, nu) = (layout.ns, layout.nu);
        let rows = law.gain.iter().map(|r| quote!([ #( #r ),* ]));
        quote! {
            /// `feedback lqr`'s gain `K` (`inputs x states`): stage `k` applies `K (x_k - x*) +
            /// v`, computed in the macro from the discretised model's Riccati equation.
            pub const FEEDBACK_GAIN: [[f64; #ns]; #nu] = [ #( #rows ),* ];
        }
    });
    quote! {
        impl #name {
            /// A controller in `f64` (`Default` gives any precision, e.g. `f32`): [`Self::BLANK`],
            /// which its first solve prepares ([`Self::prepare`]). A `const fn`, so that it can
            /// initialise a `static`.
            pub const fn new() -> Self {
                Self::BLANK
            }

            /// Arithmetic operations of one linearisation (simulation, Jacobians, penalty
            /// derivatives, condensing), counted in the macro (a penalty over an array for
            /// one entry).
            pub const GENERATED_OPERATIONS: usize = #generated_ops;

            /// Arithmetic operations of one adjoint gradient with the objective (the
            /// backward sweep counted dense), as [`Self::GENERATED_OPERATIONS`].
            pub const GRADIENT_OPERATIONS: usize = #gradient_ops;

            /// Arithmetic operations of one objective, as [`Self::GENERATED_OPERATIONS`].
            pub const OBJECTIVE_OPERATIONS: usize = #objective_ops;

            /// Whether the condensing code is unrolled over the stages (else a loop).
            pub const UNROLLED: bool = #unroll;

            #factor_const
            #feedback_gain
        }
    }
}
