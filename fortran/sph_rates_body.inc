! Body of one specialised rates routine (sph_forces; the routines are generated from it by
! tools/gen_specialisations.py). The generated routine declares the compile-time constants
! ndim, kernel_kind and pair_kind; everything else is here.
! Gather form: particle i sums over its listed neighbours j (sph_neighbours) and writes
! only its own entries. Boundary i lists fluid j only. The threads take chunks of 32 particles in
! turn: in cell order the walls (cheap) and the fluid (dear) lie in blocks, which a plain static
! split would hand to different threads; the result does not depend on the split.
integer, intent(in) :: n
real(wp), intent(in) :: pos(ndim, n), vel(ndim, n), vel_visc(ndim, n), rho(n), mass(n), p_over_rho2(n), sound(n)
! particle volumes m / rho
real(wp), intent(in) :: vol(n)
integer, intent(in) :: kind(n)
! the neighbours' pair-field records (sph_particles: pair_fields, packed by forces_compute)
real(wp), intent(in) :: pf(2 * ndim + pf_strain, n)
type(grid_t), intent(in) :: g
type(kernel_t), intent(in) :: ker
type(pair_params_t), intent(in) :: prm
real(wp), intent(in) :: sps_tau(ndim * ndim, n), nu_t(n)
! the quadratic SPS stress of the eddy-viscosity form (prm%sps_tensor; zero otherwise)
real(wp), intent(in) :: sps_nl(ndim * ndim, n)
real(wp), intent(out) :: acc(ndim, n), drho(n), xsph(ndim, n), visc_rate(n)
real(wp), intent(inout) :: vel_grad(ndim * ndim, n)
! the modified SPS's strain rate (of the previous evaluation) and its kernel average
real(wp), intent(in) :: strain(n)
real(wp), intent(inout) :: strain_avg(n)
! particle shifting: shift, velocity and density corrections (sph_shifting)
real(wp), intent(inout) :: shift_out(2 * ndim + 1, n)

! 4 lanes in 3D (about a hundred pairs per particle); in 2D (about twenty) the padding and the lane
! totals cost more than the vector sums save: one lane, the plain sums in list order
! the real kind of the pair arithmetic: wp, or sp with physics.pair_precision = "single"
! (the generated routine's pair_real); the walk, the per-particle results and the corrected
! difference's solve stay in wp
integer, parameter :: rk = pair_real, kk = rk
integer, parameter :: lanes = 1 + (pair_lanes - 1) * (ndim - 2)      ! pair_lanes in 3D, 1 in 2D
integer :: i, j, k, m, image, k_lo, k_hi, sa, a, b
real(rk) :: vi(ndim), drp(ndim), dv(ndim), dvv(ndim), gradw(ndim)
! the pair walk's separations are taken in double precision (sph_pair_walk.inc), then stored in kind rk
real(wp) :: xi(ndim), dr(ndim), r2, period(ndim), inv_period(ndim), img(ndim), sc
real(rk) :: acc_i(ndim), xsph_i(ndim), drho_i, vmax_i
real(rk) :: r2p, r, q, w, f, kq_t, kq_t3, nu_t_i
real(rk) :: rho_i, pr_i, c_i, vdotr, inv_rho_bar, coef, mu, lam, nu_pair, inv_r2eta, sgn(ndim)
! SPS only (pair_kind >= pair_sps_stress): stress of i in the frame of the image, gradient sums
real(rk) :: tau_i(ndim * ndim), grad_i(ndim * ndim), sgn2(ndim * ndim), stress(ndim), nl_i(ndim * ndim)
logical :: do_nl
logical :: seam_i, keep
! pressure_form = 1 only: sum_j V_j (P_j - P_i) grad W and the correction matrix (per image, then total)
real(rk) :: pg_i(ndim), kgc_i(ndim * ndim), vol_j
real(rk) :: ps_i(ndim), det_i, wdiff, t_w(g%max_nb + lanes - 1)
logical :: diff_form
! strain average and shifting sums (optional terms)
real(rk) :: num_s, den_s, grad_c(ndim), grad_n(ndim), grad_u(ndim, ndim), grad_rho(ndim), div_r
real(rk) :: shift(ndim), nrm(ndim), len_n, len_s
logical :: do_avg, do_shift, walk_seam_rule
! split_grad: over a fluid-first list (g%fluid_first) the shifting's fluid velocity gradient is a
! partial sum of the SPS velocity gradient, its first m_f slots (the fluid ones); kb: the first
! lane group that may hold a wall slot
logical :: split_grad
integer :: m_f, kb, kf_lo, kf_hi, kf_mid
! per-thread scratch of the passes, one slot per list entry, component-major (structure of arrays)
! so that the pair pass reads and writes unit-stride data and the compiler vectorises it; the
! slots past the m pairs, up to a multiple of `lanes`, hold zero-weight padding
integer :: jl(g%max_nb + lanes - 1)
real(rk) :: drl(g%max_nb + lanes - 1, ndim), r2l(g%max_nb + lanes - 1), t_drho(g%max_nb + lanes - 1), &
            t_acc(g%max_nb + lanes - 1, ndim), t_xsph(g%max_nb + lanes - 1, ndim), t_f(g%max_nb + lanes - 1), &
            t_vmax(g%max_nb + lanes - 1), t_ie(g%max_nb + lanes - 1), ddt, drho_h
! the neighbours' fields gathered into their list slots (the pair pass's only indirect loads);
! n_fluid is 1 for a fluid neighbour, 0 for a wall or a padding slot
real(rk) :: n_vel(g%max_nb + lanes - 1, ndim), n_vvisc(g%max_nb + lanes - 1, ndim), n_mass(g%max_nb + lanes - 1), &
            n_rho(g%max_nb + lanes - 1), n_pr(g%max_nb + lanes - 1), n_vol(g%max_nb + lanes - 1), &
            n_fluid(g%max_nb + lanes - 1), n_sound(g%max_nb + lanes - 1), n_nu_t(g%max_nb + lanes - 1), &
            n_tau(g%max_nb + lanes - 1), n_strain(g%max_nb + lanes - 1)
! The sums over the pairs: `lanes` interleaved partial sums per quantity (slot k feeds lane
! mod(k - 1, lanes) + 1), added in lane order at the end (sum over the lanes). The lanes are independent, so the
! compiler vectorises them, and the order of the additions is fixed in the source: the result is
! the same whatever the vector width (native or portable build) and the number of threads.
integer :: k0, l, mp
real(rk) :: l_drho(lanes), l_acc(lanes, ndim), l_xsph(lanes, ndim), l_grad(lanes, ndim * ndim), &
            l_pg(lanes, ndim), l_ps(lanes, ndim), l_kgc(lanes, ndim * ndim), l_num(lanes), l_den(lanes), l_s(lanes), &
            l_gc(lanes, ndim), l_gn(lanes, ndim), l_div(lanes), l_gu(lanes, ndim * ndim), l_grho(lanes, ndim), &
            l_gw(lanes, ndim), l_vj(lanes), l_t(lanes)

period = g%period(1:ndim)
inv_period = g%inv_period(1:ndim)
sa = max(1, g%sym_axis)
sc = g%sym_coord
diff_form = prm%pressure_form == 1
walk_seam_rule = g%seam_upstream
do_avg = prm%strain_average
do_shift = prm%shift%active
do_nl = prm%sps_tensor .and. pair_kind >= pair_sps_eddy
split_grad = do_shift .and. pair_kind >= pair_sps_stress .and. g%fluid_first
!$omp parallel do default(none) schedule(static, 32) &
!$omp   shared(n, pos, vel, vel_visc, rho, mass, vol, p_over_rho2, sound, kind, pf, g, ker, prm, acc, drho, xsph, visc_rate, &
!$omp          sps_tau, nu_t, vel_grad, period, inv_period, sa, sc, diff_form, strain, strain_avg, shift_out, &
!$omp          do_avg, do_shift, walk_seam_rule, sps_nl, do_nl, split_grad) private(dr, r2, nu_t_i, nl_i) &
!$omp   private(m_f, kb, kf_lo, kf_hi, kf_mid) &
!$omp   private(num_s, den_s, grad_c, grad_n, grad_u, grad_rho, div_r, shift, nrm, len_n, len_s) &
!$omp   private(pg_i, kgc_i, vol_j, ps_i, det_i, wdiff, t_w) &
!$omp   private(a, b, tau_i, grad_i, sgn2, stress, t_f, ddt, drho_h, keep, img) &
!$omp   private(n_vel, n_vvisc, n_mass, n_rho, n_pr, n_vol, n_fluid, n_sound, n_nu_t, n_tau, n_strain) &
!$omp   private(k0, l, mp, l_drho, l_acc, l_xsph, l_grad, l_pg, l_ps, l_kgc, l_num, l_den, l_gc, l_gn, l_div, l_gu) &
!$omp   private(l_grho, l_gw, l_vj, l_t, l_s) &
!$omp   private(i, j, k, m, image, k_lo, k_hi, sgn, jl, drl, r2l, t_drho, t_acc, t_xsph, t_vmax, t_ie, &
!$omp           xi, vi, drp, dv, dvv, gradw, acc_i, xsph_i, drho_i, vmax_i, &
!$omp           r2p, r, q, w, f, kq_t, kq_t3, rho_i, pr_i, c_i, vdotr, inv_rho_bar, coef, mu, lam, nu_pair, inv_r2eta, &
!$omp           seam_i)
do i = 1, n
  seam_i = grid_near_seam(g, pos(:, i))
  drho_i = 0.0_rk
  acc_i = 0.0_rk
  xsph_i = 0.0_rk
  vmax_i = 0.0_rk
  rho_i = rho(i)
  pr_i = p_over_rho2(i)
  c_i = sound(i)
  nu_t_i = nu_t(i)
  if (pair_kind >= pair_sps_stress) grad_i = 0.0_rk
  if (diff_form) then
    pg_i = 0.0_rk
    kgc_i = 0.0_rk
    ps_i = 0.0_rk
  end if
  if (do_avg) then
    ! the particle itself is part of the kernel average
    vol_j = vol(i) * real(ker%w0, rk)
    num_s = vol_j * strain(i)
    den_s = vol_j
  end if
  if (do_shift) then
    grad_c = 0.0_rk
    grad_n = 0.0_rk
    grad_u = 0.0_rk
    grad_rho = 0.0_rk
    div_r = 0.0_rk
  end if
  ! image 1: i itself over its normal entries; image 2 (near a symmetry plane): i reflected
  ! over its mirror entries, vector results reflected back (sgn)
  do image = 1, merge(2, 1, g%nnb_m(i) > 0)
    include 'sph_pair_walk.inc'
    ! the image's velocity (its normal component reflected)
    vi = vel(:, i) * sgn
    if (pair_kind >= pair_sps_stress .or. diff_form) then
      ! a tensor seen from the reflected image changes sign in its (sa, other) components
      do b = 1, ndim
        do a = 1, ndim
          sgn2(a + ndim * (b - 1)) = sgn(a) * sgn(b)
        end do
      end do
      if (pair_kind >= pair_sps_stress) tau_i = sps_tau(:, i) * sgn2
      if (do_nl) nl_i = real(sps_nl(:, i), rk) * sgn2
    end if
    if (kind(i) == kind_fluid) then
      ! over a fluid-first list (g%fluid_first) slots 1..m_f hold the fluid neighbours: a binary
      ! search for the first wall slot; m_f = 0 (nothing known) over a list in sweep order
      m_f = 0
      if (g%fluid_first) then
        kf_lo = 1
        kf_hi = m + 1
        do while (kf_lo < kf_hi)
          kf_mid = (kf_lo + kf_hi) / 2
          if (kind(jl(kf_mid)) == kind_fluid) then
            kf_lo = kf_mid + 1
          else
            kf_hi = kf_mid
          end if
        end do
        m_f = kf_lo - 1
      end if
      ! @slots-gather-begin (the generator drops this loop where the table says direct_reads)
      ! pass 1: the neighbours' fields into their slots, from their packed records
      do k = 1, m
        j = jl(k)
        do a = 1, ndim
          n_vel(k, a) = pf(a, j)
        end do
        n_mass(k) = pf(2 * ndim + pf_mass, j)
        n_rho(k) = pf(2 * ndim + pf_rho, j)
        n_pr(k) = pf(2 * ndim + pf_pr, j)
        n_vol(k) = pf(2 * ndim + pf_vol, j)
        if (pair_kind == pair_artificial) n_sound(k) = pf(2 * ndim + pf_sound, j)
        if (pair_kind >= pair_sps_eddy) then
          n_nu_t(k) = pf(2 * ndim + pf_nu_t, j)
          n_tau(k) = pf(2 * ndim + pf_tau, j)
        end if
        ! the strain rate that the modified SPS averages (a stale value with the standard SPS)
        if (pair_kind >= pair_sps_stress) n_strain(k) = pf(2 * ndim + pf_strain, j)
      end do
      ! the velocity that the viscous terms see and the fluid flag: for a known fluid neighbour its
      ! velocity and 1 (unit-stride copies instead of record loads), from the record otherwise
      do k = m_f + 1, m
        j = jl(k)
        do a = 1, ndim
          n_vvisc(k, a) = pf(ndim + a, j)
        end do
        n_fluid(k) = pf(2 * ndim + pf_fluid, j)
      end do
      do a = 1, ndim
        n_vvisc(1:m_f, a) = n_vel(1:m_f, a)
      end do
      n_fluid(1:m_f) = 1.0_rk
      ! @slots-gather-end
      ! pass 2: the pair terms, independent per pair and on unit-stride slots, so the compiler
      ! vectorises it (the same operations in the same order per pair as a scalar loop: bitwise)
      do k = 1, m
        r2p = r2l(k)
        r = sqrt(r2p)
        q = r * real(ker%inv_h, rk)
        include 'sph_kernel_eval.inc'
        do a = 1, ndim
          drp(a) = drl(k, a)
          gradw(a) = f * drp(a)
          dv(a) = vi(a) - n_vel(k, a)
          ! viscous terms see the wall's no-slip ghost velocity (vel_visc = vel for fluid)
          dvv(a) = vi(a) - n_vvisc(k, a)
        end do
        ! continuity: d rho_i/dt = sum_j m_j v_ij . grad_i W_ij
        t_drho(k) = n_mass(k) * sum(dv * gradw)
        vdotr = sum(dvv * drp)
        inv_r2eta = 1.0_rk / (r2p + real(prm%eta2, rk))
        inv_rho_bar = 2.0_rk / (rho_i + n_rho(k))
        ! symmetric pressure term: -sum_j m_j (P_i/rho_i^2 + P_j/rho_j^2) grad_i W_ij
        coef = pr_i + n_pr(k)
        select case (pair_kind)
        case (pair_artificial)
          ! Monaghan (1992): Pi_ij = -alpha c_bar mu_ij / rho_bar for approaching pairs;
          ! min() instead of a branch: receding pairs add exactly zero
          mu = real(ker%h, rk) * min(vdotr, 0.0_rk) * inv_r2eta
          coef = coef - real(prm%alpha, rk) * 0.5_rk * (c_i + n_sound(k)) * mu * inv_rho_bar
          do a = 1, ndim
            t_acc(k, a) = (n_mass(k) * coef) * gradw(a)
          end do
        case (pair_laminar)
          ! laminar, Lo & Shao (2002): + sum_j m_j 4 nu0 r_ij.grad W / ((rho_i+rho_j)(r^2+eta^2)) v_ij
          lam = 2.0_rk * real(prm%nu0, rk) * inv_rho_bar * sum(drp * gradw) * inv_r2eta
          do a = 1, ndim
            t_acc(k, a) = (n_mass(k) * coef) * gradw(a) - (n_mass(k) * lam) * dvv(a)
          end do
        case (pair_sps_eddy, pair_sps_eddy_harmonic)
          ! laminar + SPS in eddy-viscosity form: the eddy viscosity joins nu0 in the Lo & Shao pair
          ! term (which acts on v_ij itself, so it also damps row-by-row slip that the gradient
          ! cannot see) and the SPS stress is isotropic, tau = t I, a pressure-like term:
          ! + sum_j m_j (t_i/rho_i^2 + t_j/rho_j^2) grad W (sph_turbulence)
          if (pair_kind == pair_sps_eddy_harmonic) then
            ! harmonic mean between fluid particles (a jump of nu_t across the kernel passes the
            ! flux of the smaller side, as in a series of resistances); nu_t,i / 2 with a wall
            nu_pair = n_fluid(k) * (2.0_rk * nu_t_i * n_nu_t(k) / max(nu_t_i + n_nu_t(k), tiny(1.0_rk))) &
                      + (1.0_rk - n_fluid(k)) * 0.5_rk * (nu_t_i + n_nu_t(k))
          else
            nu_pair = real(prm%nu_t_weight, rk) * (nu_t_i + n_nu_t(k))
          end if
          lam = 2.0_rk * (real(prm%nu0, rk) + nu_pair) * inv_rho_bar * sum(drp * gradw) * inv_r2eta
          do a = 1, ndim
            t_acc(k, a) = (n_mass(k) * (coef - (tau_i(1) + n_tau(k)))) * gradw(a) - (n_mass(k) * lam) * dvv(a)
          end do
        case default
          ! laminar + SPS in stress form: + sum_j m_j (tau_i/rho_i^2 + tau_j/rho_j^2) . grad W
          ! (sph_turbulence), the eddy viscosity acting through the stress alone
          lam = 2.0_rk * real(prm%nu0, rk) * inv_rho_bar * sum(drp * gradw) * inv_r2eta
          j = jl(k)
          do a = 1, ndim
            stress(a) = 0.0_rk
            do b = 1, ndim
              stress(a) = stress(a) + (tau_i(a + ndim * (b - 1)) + sps_tau(a + ndim * (b - 1), j)) * gradw(b)
            end do
          end do
          do a = 1, ndim
            t_acc(k, a) = (n_mass(k) * coef) * gradw(a) - (n_mass(k) * lam) * dvv(a) - n_mass(k) * stress(a)
          end do
        end select
        ! XSPH (Monaghan 1989): v_hat_i = -sum_j m_j v_ij W_ij / rho_bar
        do a = 1, ndim
          t_xsph(k, a) = (n_mass(k) * w * inv_rho_bar) * dv(a)
        end do
        t_vmax(k) = vdotr * inv_r2eta
        t_ie(k) = inv_r2eta
        t_f(k) = f
        t_w(k) = w
      end do
      ! padding up to a whole number of lanes: every term of these slots is exactly zero
      mp = lanes * ((m + lanes - 1) / lanes)
      do k = m + 1, mp
        jl(k) = i
        drl(k, :) = 0.0_rk
        r2l(k) = 0.0_rk
        t_drho(k) = 0.0_rk
        t_acc(k, :) = 0.0_rk
        t_xsph(k, :) = 0.0_rk
        t_vmax(k) = 0.0_rk
        t_f(k) = 0.0_rk
        t_w(k) = 0.0_rk
        n_vel(k, :) = 0.0_rk
        n_vvisc(k, :) = 0.0_rk
        n_mass(k) = 0.0_rk
        n_rho(k) = rho_i
        n_pr(k) = 0.0_rk
        n_vol(k) = 0.0_rk
        n_fluid(k) = 0.0_rk
        n_strain(k) = 0.0_rk
      end do
      ! optional terms in loops of their own, so that the pair pass above stays branch-free
      if (prm%tensile) then
        ! tensile correction (Monaghan 2000): + m_j (R_i + R_j) (W / W(dp))^4 in the pressure coefficient
        do k = 1, m
          t_acc(k, :) = t_acc(k, :) + (n_mass(k) * (real(tensile_r(real(pr_i, wp)), rk) + real(tensile_r(real(n_pr(k), wp)), rk)) &
                        * (t_w(k) * real(prm%inv_w_dp, rk))**4 * t_f(k)) * drl(k, :)
        end do
      end if
      if (do_nl) then
        ! the quadratic SPS stress (sph_turbulence, physics.sps_nonlinear), a tensor in the
        ! stress form's pair term: + sum_j m_j (tau_i/rho_i^2 + tau_j/rho_j^2) . grad W
        do k = 1, m
          j = jl(k)
          do a = 1, ndim
            stress(a) = 0.0_rk
            do b = 1, ndim
              stress(a) = stress(a) + (nl_i(a + ndim * (b - 1)) + real(sps_nl(a + ndim * (b - 1), j), rk)) &
                                      * (t_f(k) * drl(k, b))
            end do
          end do
          do a = 1, ndim
            t_acc(k, a) = t_acc(k, a) - n_mass(k) * stress(a)
          end do
        end do
      end if
      if (prm%delta > 0.0_wp) then
        ! density diffusion (Molteni & Colagrossi 2009) between fluid particles, on the density
        ! minus its hydrostatic part (Fourtakas et al. 2019) so that it does not flatten the
        ! hydrostatic profile: + delta h c0 sum_j 2 (rho_ji - rho^H_ji) r_ji.grad W / (r^2+eta^2) V_j
        do k = 1, m
          drho_h = real(prm%rho0_g_over_c2, rk) * drl(k, ndim)        ! rho^H_j - rho^H_i = rho0 g (z_i - z_j) / c0^2
          ddt = real(prm%delta_h_c0, rk) * 2.0_rk * (n_rho(k) - rho_i - drho_h) * (-t_f(k) * r2l(k)) &
                * t_ie(k) * n_vol(k)
          t_drho(k) = t_drho(k) + ddt * n_fluid(k)
        end do
      end if
      ! the sums (lanes: see the declarations)
      ! lane 1 starts from the running sums (so that with one lane the additions are those of a
      ! plain loop over the list, image after image); a sign (sgn, sgn2: +-1) multiplies a sum once,
      ! not every term, which is exact
      l_drho = 0.0_rk
      l_acc = 0.0_rk
      l_xsph = 0.0_rk
      l_drho(1) = drho_i
      l_acc(1, :) = -sgn * acc_i
      l_xsph(1, :) = -sgn * xsph_i
      !GCC$ novector
      do k0 = 0, mp - lanes, lanes
        do l = 1, lanes
          l_drho(l) = l_drho(l) + t_drho(k0 + l)
          vmax_i = max(vmax_i, t_vmax(k0 + l))
        end do
        do a = 1, ndim
          do l = 1, lanes
            l_acc(l, a) = l_acc(l, a) + t_acc(k0 + l, a)
            l_xsph(l, a) = l_xsph(l, a) + t_xsph(k0 + l, a)
          end do
        end do
      end do
      drho_i = sum(l_drho(:))
      do a = 1, ndim
        acc_i(a) = -sgn(a) * sum(l_acc(:, a))
        xsph_i(a) = -sgn(a) * sum(l_xsph(:, a))
      end do
      if (pair_kind >= pair_sps_stress) then
        ! velocity gradient d u_a / d x_b = sum_j V_j (u_j - u_i)_a d_b W_ij (wall ghost velocity)
        l_grad = 0.0_rk
        kb = -1
        if (split_grad) then
          ! the fluid slots come first (1..m_f): the lane sums before group kb are the fluid's
          ! alone, the shifting's gradient (l_gu, taken there; group kb's fluid slots are added below)
          kb = lanes * (m_f / lanes)
        else
          l_grad(1, :) = -sgn2 * grad_i
        end if
        ! (the lanes sum V_j (u_i - u_j)_a d_b W; the sign, -sgn2, is applied to the sums)
        !GCC$ novector
        do k0 = 0, mp - lanes, lanes
          if (k0 == kb) l_gu = l_grad
          do b = 1, ndim
            do l = 1, lanes
              l_gw(l, 1) = t_f(k0 + l) * drl(k0 + l, b)
            end do
            do a = 1, ndim
              do l = 1, lanes
                l_grad(l, a + ndim * (b - 1)) = l_grad(l, a + ndim * (b - 1)) &
                                                + n_vol(k0 + l) * (vi(a) - n_vvisc(k0 + l, a)) * l_gw(l, 1)
              end do
            end do
          end do
        end do
        if (split_grad) then
          if (kb == mp) then
            ! every slot is fluid
            l_gu = l_grad
          else
            ! the fluid slots of group kb (a wall or padding slot adds exactly zero)
            k0 = kb
            do b = 1, ndim
              do l = 1, lanes
                l_gw(l, 1) = t_f(k0 + l) * drl(k0 + l, b)
              end do
              do a = 1, ndim
                do l = 1, lanes
                  l_gu(l, a + ndim * (b - 1)) = l_gu(l, a + ndim * (b - 1)) + n_fluid(k0 + l) &
                    * (n_vol(k0 + l) * (vi(a) - n_vvisc(k0 + l, a)) * l_gw(l, 1))
                end do
              end do
            end do
          end if
          do b = 1, ndim
            do a = 1, ndim
              k = a + ndim * (b - 1)
              grad_i(k) = grad_i(k) - sgn2(k) * sum(l_grad(:, k))
              grad_u(a, b) = grad_u(a, b) - sgn2(k) * sum(l_gu(:, k))
            end do
          end do
        else
          do a = 1, ndim * ndim
            grad_i(a) = -sgn2(a) * sum(l_grad(:, a))
          end do
        end if
      end if
      if (diff_form) then
        ! S = sum_j V_j (P_j - P_i) grad_i W_ij and M = -sum_j V_j f r_ij (x) r_ij (= I in a full
        ! support), so that M^-1 S is exact for a linear pressure field; M is symmetric: its upper
        ! triangle is summed, the lower one copied from it before the solve
        l_pg = 0.0_rk
        l_ps = 0.0_rk
        l_kgc = 0.0_rk
        !GCC$ novector
        do k0 = 0, mp - lanes, lanes
          do l = 1, lanes
            k = k0 + l
            l_t(l) = n_vol(k) * (n_pr(k) * n_rho(k) * n_rho(k) - pr_i * rho_i * rho_i) * t_f(k)
            l_vj(l) = n_mass(k) * (pr_i + n_pr(k)) * t_f(k)
            l_s(l) = n_vol(k) * t_f(k)
          end do
          do a = 1, ndim
            do l = 1, lanes
              l_pg(l, a) = l_pg(l, a) + l_t(l) * drl(k0 + l, a)
              l_ps(l, a) = l_ps(l, a) + l_vj(l) * drl(k0 + l, a)
            end do
          end do
          do b = 1, ndim
            do a = 1, b
              do l = 1, lanes
                l_kgc(l, a + ndim * (b - 1)) = l_kgc(l, a + ndim * (b - 1)) - l_s(l) * drl(k0 + l, a) * drl(k0 + l, b)
              end do
            end do
          end do
        end do
        do a = 1, ndim
          pg_i(a) = pg_i(a) + sgn(a) * sum(l_pg(:, a))
          ps_i(a) = ps_i(a) + sgn(a) * sum(l_ps(:, a))
        end do
        do b = 1, ndim
          do a = 1, b
            kgc_i(a + ndim * (b - 1)) = kgc_i(a + ndim * (b - 1)) + sgn2(a + ndim * (b - 1)) * sum(l_kgc(:, a + ndim * (b - 1)))
          end do
        end do
      end if
      if (do_avg) then
        ! the modified SPS: Shepard average of the strain rate over the fluid neighbours (sph_turbulence)
        l_num = 0.0_rk
        l_den = 0.0_rk
        l_num(1) = num_s
        l_den(1) = den_s
        !GCC$ novector
        do k0 = 0, mp - lanes, lanes
          do l = 1, lanes
            k = k0 + l
            l_vj(l) = n_vol(k) * t_w(k) * n_fluid(k)
            l_num(l) = l_num(l) + l_vj(l) * n_strain(k)
            l_den(l) = l_den(l) + l_vj(l)
          end do
        end do
        num_s = sum(l_num(:))
        den_s = sum(l_den(:))
      end if
      if (do_shift) then
        ! particle shifting (sph_shifting): the concentration gradient with the anti-clumping factor
        ! (walls count, so fluid is not shifted into them), the plain gradient and the divergence of
        ! position for the free-surface test, and the fluid's velocity and density gradients for the
        ! first-order corrections; a mirror image's vectors are reflected back (sgn)
        l_gc = 0.0_rk
        l_gn = 0.0_rk
        l_div = 0.0_rk
        l_grho = 0.0_rk
        l_gc(1, :) = sgn * grad_c
        l_gn(1, :) = sgn * grad_n
        l_div(1) = div_r
        l_grho(1, :) = sgn * grad_rho
        !GCC$ novector
        do k0 = 0, mp - lanes, lanes
          do l = 1, lanes
            k = k0 + l
            ! clump (the anti-clumping factor) times V_j, and V_j for the fluid only
            l_t(l) = n_vol(k) * (1.0_rk + 0.2_rk * (t_w(k) * real(prm%shift%inv_w_dx, rk))**4)
            l_vj(l) = n_vol(k) * n_fluid(k)
            l_div(l) = l_div(l) - n_vol(k) * t_f(k) * r2l(k)
          end do
          do a = 1, ndim
            do l = 1, lanes
              l_gw(l, a) = t_f(k0 + l) * drl(k0 + l, a)
              l_gc(l, a) = l_gc(l, a) + l_t(l) * l_gw(l, a)
              l_gn(l, a) = l_gn(l, a) + n_vol(k0 + l) * l_gw(l, a)
              l_grho(l, a) = l_grho(l, a) + l_vj(l) * (n_rho(k0 + l) - rho_i) * l_gw(l, a)
            end do
          end do
        end do
        div_r = sum(l_div(:))
        do a = 1, ndim
          grad_c(a) = sgn(a) * sum(l_gc(:, a))
          grad_n(a) = sgn(a) * sum(l_gn(:, a))
          grad_rho(a) = sgn(a) * sum(l_grho(:, a))
        end do
        if (.not. split_grad) then
          ! the fluid's velocity gradient (with the SPS gradient over a fluid-first list it was
          ! taken above, as a partial sum)
          l_gu = 0.0_rk
          do b = 1, ndim
            l_gu(1, 1 + ndim * (b - 1):ndim * b) = grad_u(:, b)
          end do
          !GCC$ novector
          do k0 = 0, mp - lanes, lanes
            do l = 1, lanes
              l_vj(l) = n_vol(k0 + l) * n_fluid(k0 + l)
            end do
            do b = 1, ndim
              do l = 1, lanes
                l_gw(l, b) = sgn(b) * (t_f(k0 + l) * drl(k0 + l, b))
              end do
            end do
            do b = 1, ndim
              do a = 1, ndim
                do l = 1, lanes
                  l_gu(l, a + ndim * (b - 1)) = l_gu(l, a + ndim * (b - 1)) &
                                                + l_vj(l) * sgn(a) * (n_vel(k0 + l, a) - vi(a)) * l_gw(l, b)
                end do
              end do
            end do
          end do
          do b = 1, ndim
            do a = 1, ndim
              k = a + ndim * (b - 1)
              grad_u(a, b) = sum(l_gu(:, k))
            end do
          end do
        end if
      end if
    else
      ! boundary particles: continuity only, over their fluid neighbours
      do k = 1, m
        j = jl(k)
        drp = drl(k, :)
        r = sqrt(r2l(k))
        q = r * real(ker%inv_h, rk)
        include 'sph_kernel_eval.inc'
        gradw = f * drp
        dv = vi - vel(:, j)
        drho_i = drho_i + mass(j) * sum(dv * gradw)
      end do
    end if
  end do
  if (diff_form .and. kind(i) == kind_fluid) then
    ! the corrected difference in a (nearly) full support, blended into the symmetric form
    ! where the support is truncated (free surface, splashes): there the correction is
    ! ill-conditioned and unstable, while the symmetric form's P ~ 0 makes its residue small
    do b = 1, ndim - 1
      do a = b + 1, ndim
        kgc_i(a + ndim * (b - 1)) = kgc_i(b + ndim * (a - 1))
      end do
    end do
    det_i = real(kgc_det(ndim, real(kgc_i, wp)), rk)
    wdiff = min(max((det_i - 0.45_rk) / 0.25_rk, 0.0_rk), 1.0_rk)
    ! the sums above hold the symmetric pressure term (-ps_i): swap the share wdiff of it
    acc_i = acc_i + wdiff * (ps_i - real(kgc_solve(ndim, real(kgc_i, wp), real(pg_i, wp)), rk) / rho_i)
  end if
  if (kind(i) == kind_fluid) then
    if (do_avg) strain_avg(i) = num_s / den_s
    if (do_shift) then
      ! shift = -D grad C; on a free surface only its tangential part, so particles are not pushed
      ! out of the fluid (the normal points out of the fluid, against the plain gradient)
      shift = -real(prm%shift%diffusion, rk) * grad_c
      if (div_r < real(prm%shift%surface_div, rk)) then
        len_n = sqrt(sum(grad_n * grad_n))
        if (len_n > 0.0_rk) then
          nrm = -grad_n / len_n
          shift = shift - sum(shift * nrm) * nrm
        end if
      end if
      len_s = sqrt(sum(shift * shift))
      if (len_s > real(prm%shift%max_shift, rk)) shift = shift * (real(prm%shift%max_shift, rk) / len_s)
      shift_out(1:ndim, i) = shift
      do a = 1, ndim
        shift_out(ndim + a, i) = sum(grad_u(a, :) * shift)
      end do
      shift_out(2 * ndim + 1, i) = sum(grad_rho * shift)
    end if
  else
    if (do_avg) strain_avg(i) = strain(i)
    if (do_shift) shift_out(:, i) = 0.0_rk
  end if
  acc(:, i) = acc_i
  xsph(:, i) = xsph_i
  visc_rate(i) = vmax_i
  drho(i) = drho_i
  if (pair_kind >= pair_sps_stress) vel_grad(:, i) = grad_i
end do
!$omp end parallel do
