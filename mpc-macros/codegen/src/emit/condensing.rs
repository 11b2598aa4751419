//! The condensing programs of [`crate::condense`] as Rust: each placeholder read from where
//! its [`Source`] says, each output stored where its [`Place`] says, unrolled or as a loop
//! over the stages.

use proc_macro2::TokenStream;
use quote::{ToTokens, format_ident, quote};

use super::code::{constant, guarded, index, straight_line};
use crate::condense::{
    Condensing, Layout, Place, Program, Row, SoftSide, Source, Stage, StagePlace,
};

/// The condensing code.
pub struct CondensingCode {
    /// Unrolled over the stages, or a loop.
    pub unrolled: bool,
    /// A loop that sums the Hessian in the workspace (not mode `qp`'s, which is constant).
    pub sums_hessian: bool,
    /// No condensing per solve: the kernels take the linear term by the adjoint
    /// ([`Condensing::adjoint`]).
    pub adjoint: bool,
    /// The stage-wise condensing: the stages' linearisation into the workspace's
    /// `LqStages`, which condenses and factorises ([`Condensing::stagewise`]).
    pub stagewise: bool,
    /// The stores of constants, run once when the workspace is made.
    pub init: TokenStream,
    /// The code of each condensing.
    pub per_solve: TokenStream,
}

impl quote::ToTokens for Stage {
    fn to_tokens(&self, tokens: &mut TokenStream) {
        match self {
            Stage::At(k) => index(*k).to_tokens(tokens),
            Stage::Loop => format_ident!("k").to_tokens(tokens),
        }
    }
}

/// The code of `c`.
pub fn condensing(layout: &Layout, c: &Condensing) -> CondensingCode {
    let mut init = TokenStream::new();
    let mut per_solve = TokenStream::new();
    if let Some(u) = &c.unrolled {
        let (code, constants) = stores(layout, u);
        init.extend(constants);
        per_solve = code;
    }
    if let (Some(h), Some(rows)) = (&c.hessian, &c.row_coefficients) {
        init.extend(constant_tables(h, rows));
    }
    if let Some(s) = &c.stagewise {
        let (per_solve, constants) = stagewise(layout, &s.stage, &s.last);
        init.extend(constants);
        return CondensingCode {
            unrolled: false,
            sums_hessian: false,
            adjoint: false,
            stagewise: true,
            init,
            per_solve,
        };
    }
    let Some(l) = &c.looped else {
        return CondensingCode {
            unrolled: !c.adjoint,
            sums_hessian: false,
            adjoint: c.adjoint,
            stagewise: false,
            init,
            per_solve,
        };
    };
    let (nuc, ns, np) = (layout.nuc, layout.ns, layout.np);
    let pairs = layout.move_pairs();
    // The start's constants go to the per-solve code too: the sums are overwritten.
    let (start_code, start_init) = stores(layout, &l.start);
    // So do a stage's: the loop writes every stage.
    let body = |p: &Program| {
        let (code, constants) = stores(layout, p);
        quote!({ #code #constants })
    };
    let stages = over_stages(np, &body(&l.stage), &body(&l.last));
    let zero = quote!(<T as ::mpc_runtime::Real>::ZERO);
    let copy_h = l.sums_hessian.then(|| {
        quote! {
            for a in 0..#nuc {
                for b in 0..=a {
                    qp.h[a][b] = self.hsum[a][b];
                    qp.h[b][a] = self.hsum[a][b];
                }
            }
        }
    });
    let reset_curv = layout
        .exact_hessian
        .then(|| quote!(self.curv = [[#zero; #pairs]; #ns];));
    let reset_drift = layout
        .multiple_shooting
        .then(|| quote!(self.drift = [#zero; #ns];));
    CondensingCode {
        unrolled: false,
        sums_hessian: l.sums_hessian,
        adjoint: false,
        stagewise: false,
        init,
        per_solve: quote! {
            #start_code
            #start_init
            self.sens = [[#zero; #nuc]; #ns];
            #reset_curv
            #reset_drift
            #stages
            #copy_h
            for a in 0..#nuc {
                qp.g[a] = self.gsum[a];
            }
        },
    }
}

/// The stage-wise condensing: each stage's linearisation stored by its loop's body, then
/// the runtime condenses the horizon into the QP and factorises its Hessian (a factor that
/// fails leaves the solver to factorise, and report, the solve); and the stores of the
/// stages' constant entries, made once when the workspace is.
fn stagewise(layout: &Layout, stage: &Program, last: &Program) -> (TokenStream, TokenStream) {
    let ((stage, stage_constants), (last, last_constants)) =
        (stores(layout, stage), stores(layout, last));
    let np = layout.np;
    let rows = stagewise_rows(layout);
    let stages = over_stages(np, &stage, &last);
    let per_solve = quote! {
        #stages
        self.stages.condense(&mut qp.h, &mut qp.g);
        self.factored = self.stages.factor(&qp.h, &mut self.factor).is_ok();
        #rows
    };
    let constants = over_stages(np, &quote!({ #stage_constants }), &last_constants);
    (per_solve, constants)
}

/// `stage` (a block) for stages `0 .. np - 1`, then `last` for the last stage, each with its
/// `k`.
fn over_stages(np: usize, stage: &TokenStream, last: &TokenStream) -> TokenStream {
    let last_k = np - 1;
    quote! {
        for k in 0..#last_k #stage
        {
            let k: usize = #last_k;
            #last
        }
    }
}

/// The stage-wise condensing's rows of the bounds on states and outputs: per side and stage
/// it holds at, the coefficients from the stages and the offset `ybar - a' ubar`. A side whose
/// quantity and stages an earlier side's are (the other side of the same bound) has the same
/// rows: they are copied from it rather than computed again.
fn stagewise_rows(layout: &Layout) -> TokenStream {
    let nuc = layout.nuc;
    let sides: Vec<_> = layout.sides().collect();
    let rows = sides.iter().enumerate().map(|(s, side)| {
        let (base, first, last, o) = (
            index(layout.side_base(s)),
            index(side.first),
            index(side.last),
            index(side.observed),
        );
        let same =
            |e: &&SoftSide| (e.observed, e.first, e.last) == (side.observed, side.first, side.last);
        if let Some(earlier) = sides[..s].iter().position(same) {
            let from = index(layout.side_base(earlier));
            return quote! {
                for k in #first..=#last {
                    let (r, from) = (#base + k - #first, #from + k - #first);
                    let (done, rest) = qp.a.split_at_mut(r);
                    rest[0][..#nuc].copy_from_slice(&done[from][..#nuc]);
                    self.offset[r] = self.offset[from];
                }
            };
        }
        quote! {
            for k in #first..=#last {
                let r = #base + k - #first;
                self.stages.row_into(k, &self.row_c[k][#o], &self.row_d[k][#o], &mut qp.a[r]);
                let mut offset = self.row_y[k][#o];
                for (a, u) in qp.a[r][..#nuc].iter().zip(moves.as_flattened()) {
                    offset -= *a * *u;
                }
                self.offset[r] = offset;
            }
        }
    });
    quote!(#( #rows )*)
}

/// Mode `qp` looped: the constant Hessian's lower triangle and the rows' non-zero
/// coefficients as tables, and the loops that fill the QP from them (one literal per entry,
/// not a statement).
fn constant_tables(h: &[Vec<f64>], rows: &[(usize, usize, f64)]) -> TokenStream {
    let nuc = h.len();
    let lower: Vec<f64> = (0..nuc)
        .flat_map(|a| (0..=a).map(move |b| h[a][b]))
        .collect();
    let count = lower.len();
    let mut code = quote! {
        static HESSIAN: [f64; #count] = [ #( #lower ),* ];
        for a in 0..#nuc {
            for b in 0..=a {
                let v = T::constant(HESSIAN[a * (a + 1) / 2 + b]);
                qp.h[a][b] = v;
                qp.h[b][a] = v;
            }
        }
    };
    if !rows.is_empty() {
        let count = rows.len();
        let entries = rows.iter().map(|(r, c, v)| quote!((#r, #c, #v)));
        code.extend(quote! {
            static ROW_COEFFICIENTS: [(usize, usize, f64); #count] = [ #( #entries ),* ];
            for &(r, c, v) in ROW_COEFFICIENTS.iter() {
                qp.a[r][c] = T::constant(v);
            }
        });
    }
    quote!({ #code })
}

/// The code storing a program's outputs: a block computing and storing the run-time ones,
/// and the stores of the constant ones.
fn stores(layout: &Layout, p: &Program) -> (TokenStream, TokenStream) {
    let ty = quote!(T);
    let variables = p.variables();
    let ids: Vec<_> = variables.iter().map(|s| s.id).collect();
    let input = |k: u32| source(layout, p.sources[k as usize]);
    let sl = straight_line(&p.graph, &ids, &ty, "c", &input);
    let body = sl.body;
    let assign = variables
        .iter()
        .zip(&sl.values)
        .map(|(s, v)| store(s.place, v));
    let init = p
        .constants()
        .map(|(s, v)| store(s.place, &constant(&ty, v)));
    (quote!({ #body #( #assign )* }), quote!(#( #init )*))
}

/// `place = value;`, and the mirrored place too for the Hessian; a row's only at the stages
/// its side holds at.
fn store(place: Place, v: &TokenStream) -> TokenStream {
    let row = |r: Row| match r.stage {
        Stage::At(k) => index(r.base + k - r.first).into_token_stream(),
        Stage::Loop if r.base == r.first => quote!(k),
        Stage::Loop if r.base > r.first => {
            let base = index(r.base - r.first);
            quote!(#base + k)
        }
        Stage::Loop => {
            let back = index(r.first - r.base);
            quote!(k - #back)
        }
    };
    let guarded = |r: Row, code: TokenStream| guarded(r.guard, code);
    match place {
        Place::Hessian(a, b) => {
            let (ia, ib) = (index(a), index(b));
            let mirror = (a != b).then(|| quote!(qp.h[#ib][#ia] = #v;));
            quote!(qp.h[#ia][#ib] = #v; #mirror)
        }
        Place::Gradient(a) => {
            let a = index(a);
            quote!(qp.g[#a] = #v;)
        }
        Place::RowCoefficient(r, c) => {
            let (i, c) = (row(r), index(c));
            guarded(r, quote!(qp.a[#i][#c] = #v;))
        }
        Place::Offset(r) => {
            let i = row(r);
            guarded(r, quote!(self.offset[#i] = #v;))
        }
        Place::HessianSum(a, b) => {
            let (a, b) = (index(a), index(b));
            quote!(self.hsum[#a][#b] = #v;)
        }
        Place::GradientSum(a) => {
            let a = index(a);
            quote!(self.gsum[#a] = #v;)
        }
        Place::Sensitivity(i, c) => {
            let (i, c) = (index(i), index(c));
            quote!(self.sens[#i][#c] = #v;)
        }
        Place::Curvature(i, e) => {
            let (i, e) = (index(i), index(e));
            quote!(self.curv[#i][#e] = #v;)
        }
        Place::Drift(i) => {
            let i = index(i);
            quote!(self.drift[#i] = #v;)
        }
        Place::Stagewise(p) => {
            let (field, at) = match p {
                StagePlace::A(i, j) => ("a", vec![i, j]),
                StagePlace::B(i, j) => ("b", vec![i, j]),
                StagePlace::Q(i, j) => ("q", vec![i, j]),
                StagePlace::S(i, j) => ("s", vec![i, j]),
                StagePlace::R(i, j) => ("r", vec![i, j]),
                StagePlace::Qv(i) => ("qv", vec![i]),
                StagePlace::Rv(i) => ("rv", vec![i]),
                StagePlace::RowC(o, i) => ("row_c", vec![o, i]),
                StagePlace::RowD(o, j) => ("row_d", vec![o, j]),
                StagePlace::RowY(o) => ("row_y", vec![o]),
            };
            let at = at.into_iter().map(index);
            let owner = match p {
                StagePlace::RowC(..) | StagePlace::RowD(..) | StagePlace::RowY(..) => quote!(self),
                _ => quote!(self.stages),
            };
            let field = format_ident!("{}", field);
            quote!(#owner.#field[k] #( [#at] )* = #v;)
        }
    }
}

/// The move stage `k` applies, as an expression of `k`: `k.min(Nc - 1)` when the last move
/// is held, else a look-up in the block table.
pub(super) fn stage_move(layout: &Layout) -> TokenStream {
    if layout.last_held() {
        let last = index(layout.nc - 1);
        return quote!(k.min(#last));
    }
    let table = layout.stage_move.iter().map(|m| index(*m));
    quote!([ #( #table ),* ][k])
}

/// Whether stage `k` is its block's first, as an expression of `k`: `k < Nc` when the last
/// move is held, else a look-up in the block table.
pub(super) fn starts_block(layout: &Layout) -> TokenStream {
    if layout.last_held() {
        let nc = index(layout.nc);
        return quote!(k < #nc);
    }
    let table = (0..layout.np).map(|k| layout.starts_block(k));
    quote!([ #( #table ),* ][k])
}

/// The Rust expression of a placeholder.
fn source(layout: &Layout, s: Source) -> TokenStream {
    let one = quote!(<T as ::mpc_runtime::Real>::ONE);
    let zero = quote!(<T as ::mpc_runtime::Real>::ZERO);
    let nu = layout.nu;
    match s {
        Source::Ubar(c) => {
            let (j, i) = (index(c / nu), index(c % nu));
            quote!(moves[#j][#i])
        }
        Source::Uref(i) => {
            let i = index(i);
            quote!(uref[#i])
        }
        Source::Uprev(i) => {
            let i = index(i);
            quote!(uprev[#i])
        }
        Source::Jac(s, i) => {
            let i = index(i);
            quote!(self.jac[#s][#i])
        }
        Source::Obs(s, i) => {
            let i = index(i);
            quote!(self.obs[#s][#i])
        }
        Source::ObsJac(s, i) => {
            let i = index(i);
            quote!(self.obs_jac[#s][#i])
        }
        Source::Ref(s, c) => {
            let c = index(c);
            quote!(reference.track[#s][#c])
        }
        Source::Sens(i, c) => {
            let (i, c) = (index(i), index(c));
            quote!(self.sens[#i][#c])
        }
        Source::Curv(i, e) => {
            let (i, e) = (index(i), index(e));
            quote!(self.curv[#i][#e])
        }
        Source::H(a, b) => {
            let (a, b) = (index(a), index(b));
            quote!(self.hsum[#a][#b])
        }
        Source::G(a) => {
            let a = index(a);
            quote!(self.gsum[#a])
        }
        Source::Applies(j) => {
            let j = index(j);
            let m = stage_move(layout);
            quote!(if #m == #j { #one } else { #zero })
        }
        Source::StartsBlock => {
            let starts = starts_block(layout);
            quote!(if #starts { #one } else { #zero })
        }
        Source::PenH(s, j, i) => {
            let (f, i) = (format_ident!("pen{}_h", j), index(i));
            quote!(self.#f[#s][#i])
        }
        Source::PenG(s, j, i) => {
            let (f, i) = (format_ident!("pen{}_g", j), index(i));
            quote!(self.#f[#s][#i])
        }
        Source::Defect(s, i) => {
            let i = index(i);
            quote!(self.defect[#s][#i])
        }
        Source::Drift(i) => {
            let i = index(i);
            quote!(self.drift[#i])
        }
        Source::Start(s, i) => {
            let i = index(i);
            quote!(self.xbar[#s][#i])
        }
        Source::StageMove(i) => {
            let i = index(i);
            quote!(moves[k][#i])
        }
    }
}
