//! The objective's terms as code: the tracking, terminal and soft-bound terms at a stage,
//! the input and increment terms of the moves, each beside its derivative.

use proc_macro2::TokenStream;
use quote::{format_ident, quote};

use super::code::{constant, guarded};
use super::kernels::limit_expr;
use crate::condense::{Layout, SoftSide};

/// The objective's terms as code: what the linearisation, the adjoint gradient and the
/// prediction sum at each stage and over the moves, beside each term its derivative in the
/// observed quantities (`dy`, for the adjoint gradient).
pub(super) struct Costs {
    /// Stage `k`'s tracking and soft-bound terms, at `obs`.
    pub(super) stage: TokenStream,
    /// Their derivatives in the observed quantities, into `dy`.
    pub(super) stage_derivative: TokenStream,
    /// The tracking terms' derivatives alone (the QP's smooth objective: its soft bounds
    /// are slacks), into `dy`.
    pub(super) tracking_derivative: TokenStream,
    /// The terminal terms (at the last stage), if any.
    pub(super) terminal: Option<TokenStream>,
    /// Their derivatives.
    pub(super) terminal_derivative: Option<TokenStream>,
    /// After the stages: the `per_horizon` soft terms, and the input and increment terms of
    /// `moves`.
    pub(super) moves: TokenStream,
    /// Their gradient in the moves, into the flat `grad`.
    pub(super) moves_gradient: TokenStream,
    /// Stage `k`'s violation of the hard bounds on states and outputs, at `obs` (and of the
    /// applied inputs under `feedback`, at `applied`), added to `violation` (the SQP's merit
    /// weighs it).
    pub(super) hard_violation: TokenStream,
    /// Before the stages: the worst violation so far of each soft side with one slack for
    /// all its stages (`per_horizon`), and where (the terms `moves` adds after the stages).
    pub(super) before: TokenStream,
}

impl Costs {
    pub(super) fn new(layout: &Layout) -> Costs {
        let real = quote!(::mpc_runtime::Real);
        let zero = quote!(<T as #real>::ZERO);
        let t = |v: f64| constant(&quote!(T), v);
        let term = |term: &crate::condense::Term| {
            let (o, c) = (term.right.observed, term.right.column);
            let (w, w2) = (t(term.weight), t(2.0 * term.weight));
            let derivative = {
                let a = term.left.observed;
                quote!(dy[#a] += #w2 * (obs[#o] - reference.track[k][#c]);)
            };
            if term.left == term.right {
                let value = quote! {
                    let e = obs[#o] - reference.track[k][#c];
                    cost += #w * e * e;
                };
                return (value, derivative);
            }
            let (a, ca) = (term.left.observed, term.left.column);
            let value = quote! {
                cost += #w * (obs[#a] - reference.track[k][#ca]) * (obs[#o] - reference.track[k][#c]);
            };
            (value, derivative)
        };
        let (mut stage, mut stage_derivative): (TokenStream, TokenStream) =
            layout.track.iter().map(term).unzip();
        let tracking_derivative = stage_derivative.clone();
        let (terminal, terminal_derivative): (TokenStream, TokenStream) =
            layout.terminal.iter().map(term).unzip();
        let (mut before, mut per_horizon) = (TokenStream::new(), TokenStream::new());
        for (s, side) in layout.soft.iter().enumerate() {
            let o = side.observed;
            let Some((viol, sign)) = violation(side) else {
                continue;
            };
            let l2 = side.l2;
            let (w, rho, rho2) = (t(side.weight), t(l2), t(2.0 * l2));
            if side.per_horizon {
                // One slack: the worst violation over the stages, its term after them.
                let worst = format_ident!("worst{}", s);
                before.extend(quote!(let mut #worst: (T, usize) = (#zero, 0);));
                stage.extend(holding(
                    side,
                    layout.np,
                    quote! {
                        let v = #viol;
                        if v > #worst.0 {
                            #worst = (v, k);
                        }
                    },
                ));
                per_horizon.extend(quote!(cost += #w * #worst.0 + #rho * #worst.0 * #worst.0;));
                stage_derivative.extend(quote! {
                    if k == #worst.1 && #worst.0 > #zero {
                        dy[#o] += #sign * (#w + #rho2 * #worst.0);
                    }
                });
                continue;
            }
            stage.extend(holding(
                side,
                layout.np,
                quote! {
                    let v = #viol;
                    if v > #zero {
                        cost += #w * v + #rho * v * v;
                    }
                },
            ));
            stage_derivative.extend(holding(
                side,
                layout.np,
                quote! {
                    let v = #viol;
                    if v > #zero {
                        dy[#o] += #sign * (#w + #rho2 * v);
                    }
                },
            ));
        }
        let mut hard_violation = TokenStream::new();
        for side in &layout.hard {
            let Some((viol, _)) = violation(side) else {
                continue;
            };
            hard_violation.extend(holding(
                side,
                layout.np,
                quote!(violation += #real::max(#viol, #zero);),
            ));
        }
        let (nu, nc) = (layout.nu, layout.nc);
        let mut moves = per_horizon;
        let mut moves_gradient = TokenStream::new();
        let scaled = layout.input_weight_scale.iter().any(|s| *s != 1.0);
        for i in 0..nu {
            let (r, w) = (layout.input_weight[i], layout.rate_weight[i]);
            // Per move, for `per stage` input weights.
            let (r1, r2) = if scaled {
                let (one, two) = layout
                    .input_weight_scale
                    .iter()
                    .map(|s| (t(r * s), t(2.0 * r * s)))
                    .unzip::<_, _, Vec<_>, Vec<_>>();
                (quote!([ #( #one ),* ][j]), quote!([ #( #two ),* ][j]))
            } else {
                (t(r), t(2.0 * r))
            };
            let (w1, w2) = (t(w), t(2.0 * w));
            // Without the first increment term, the first move's "previous" is itself.
            let first = if layout.rate_from_previous {
                quote!(uprev[#i])
            } else {
                quote!(moves[0][#i])
            };
            moves.extend(quote! {
                for j in 0..#nc {
                    let e = moves[j][#i] - uref[#i];
                    let d = moves[j][#i] - if j == 0 { #first } else { moves[j - 1][#i] };
                    cost += #r1 * e * e + #w1 * d * d;
                }
            });
            moves_gradient.extend(quote! {
                for j in 0..#nc {
                    let previous = if j == 0 { #first } else { moves[j - 1][#i] };
                    grad[j * #nu + #i] += #r2 * (moves[j][#i] - uref[#i]) + #w2 * (moves[j][#i] - previous);
                    if j > 0 {
                        grad[(j - 1) * #nu + #i] -= #w2 * (moves[j][#i] - previous);
                    }
                }
            });
        }
        let present = |code: TokenStream| (!code.is_empty()).then_some(code);
        Costs {
            stage,
            stage_derivative,
            tracking_derivative,
            terminal: present(terminal),
            terminal_derivative: present(terminal_derivative),
            moves,
            moves_gradient,
            hard_violation,
            before,
        }
    }

    /// The terminal terms at the last stage `np - 1`, where there are any.
    pub(super) fn at_terminal(code: &Option<TokenStream>, np: usize) -> Option<TokenStream> {
        let last = np - 1;
        code.as_ref().map(|c| quote!(if k == #last { #c }))
    }
}

/// How far the observed value (for a side of an applied input, `applied`, the input the
/// stage applies) lies beyond `side`'s limit (negative inside), and the sign of its
/// derivative in that value; none for a side without a limit.
fn violation(side: &SoftSide) -> Option<(TokenStream, TokenStream)> {
    let (o, limit) = (side.observed, limit_expr(&side.limit)?);
    let real = quote!(::mpc_runtime::Real);
    let value = match side.applied {
        true => quote!(applied[#o]),
        false => quote!(obs[#o]),
    };
    Some(if side.upper {
        (quote!(#value - #limit), quote!(<T as #real>::ONE))
    } else {
        (quote!(#limit - #value), quote!(-<T as #real>::ONE))
    })
}

/// `code` at the stages `k` of `0..np` where `side` holds.
fn holding(side: &SoftSide, np: usize, code: TokenStream) -> TokenStream {
    match side.guard(0..np) {
        Some(guard) => guarded(guard, code),
        None => TokenStream::new(),
    }
}
