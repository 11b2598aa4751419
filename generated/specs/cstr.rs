// do-mpc's continuously stirred tank reactor (its `examples/CSTR`): the van de Vusse
// reactions A -> B -> C and 2A -> D, the feed and the jacket's heat as inputs, the product B
// kept at 0.6 mol/l. In physical units, as do-mpc's scaling of the inputs (F by 100, Q_dot
// by 2000) turns its rate weights 0.1 and 1e-3 into 1e-5 and 2.5e-10: every gradient of
// the cost is of order 1e-3, the case an absolute stopping test gets wrong.
mpc_macros::mpc! {
    /// do-mpc's CSTR: concentrations of A and B [mol/l], reactor and jacket temperatures
    /// \[degC\]; feed rate F [1/h] and heat removed by the jacket Q_dot \[kW\].
    pub controller Cstr {
        states { c_a, c_b, t_r, t_k }
        inputs { f, q_dot }
        params {
            k0_ab = 1.287e12, k0_bc = 1.287e12, k0_ad = 9.043e9,
            e_ab = 9758.3, e_bc = 9758.3, e_ad = 8560.0,
            h_ab = 4.2, h_bc = -11.0, h_ad = -41.85,
            rho = 0.9342, cp = 3.01, cp_k = 2.0, a_r = 0.215, v_r = 10.01, m_k = 5.0,
            t_in = 130.0, k_w = 4032.0, c_a0 = 5.1,
        }
        let k1 = k0_ab * exp(-e_ab / (t_r + 273.15));
        let k2 = k0_bc * exp(-e_bc / (t_r + 273.15));
        let k3 = k0_ad * exp(-e_ad / (t_r + 273.15));
        dynamics continuous {
            c_a = f * (c_a0 - c_a) - k1 * c_a - k3 * c_a^2,
            c_b = -f * c_b + k1 * c_a - k2 * c_b,
            t_r = (k1 * c_a * h_ab + k2 * c_b * h_bc + k3 * c_a^2 * h_ad) / (-rho * cp)
                + f * (t_in - t_r) + k_w * a_r * (t_k - t_r) / (rho * cp * v_r),
            t_k = (q_dot + k_w * a_r * (t_r - t_k)) / (m_k * cp_k),
        }
        discretize rk4(dt = 0.005, substeps = 2);
        horizon { prediction = 20, control = 20 }
        cost {
            track [c_b] weight 1;
            input_rate weight diag(1e-5, 2.5e-10);
        }
        constraints {
            5 <= f <= 100;
            -8500 <= q_dot <= 0;
            0.1 <= c_a, c_b <= 2 soft(100);
            50 <= t_r <= 135 soft(100);
            50 <= t_k <= 140 soft(100);
        }
        solver sqp(max_iter = 100, tol = 1e-12);
    }
}
