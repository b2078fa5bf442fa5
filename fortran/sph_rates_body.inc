! Body of one specialised rates routine (sph_forces). The including routine declares the
! compile-time constants ndim, kernel_kind and visc_kind; everything else is here.
! Gather form: particle i sums over its neighbours j and writes only its own entries.
integer, intent(in) :: n
real(wp), intent(in) :: pos(ndim, n), vel(ndim, n), vel_visc(ndim, n), rho(n), mass(n), p_over_rho2(n), sound(n)
integer, intent(in) :: kind(n)
type(grid_t), intent(in) :: g
type(kernel_t), intent(in) :: ker
type(pair_params_t), intent(in) :: prm
real(wp), intent(out) :: acc(ndim, n), drho(n), xsph(ndim, n), visc_rate(n)

integer :: i, j, cell, o2, o3, seg, nseg, seg_lo(2), seg_hi(2), ic(max_dim), jc(max_dim), nb(max_dim)
real(wp) :: seg_shift(2), xi(ndim), vi(ndim), dr(ndim), dv(ndim), dvv(ndim), gradw(ndim), shift(max_dim)
real(wp) :: acc_i(ndim), xsph_i(ndim), drho_i, vmax_i
real(wp) :: r2, r, q, w, f, kq_t, kq_t3
real(wp) :: rho_i, pr_i, c_i, vdotr, inv_rho_bar, coef, mu, lam, inv_r2eta
logical :: fluid_i

nb = 0
nb(1:ndim) = 1
!$omp parallel do default(none) schedule(static) &
!$omp   shared(n, pos, vel, vel_visc, rho, mass, p_over_rho2, sound, kind, g, ker, prm, acc, drho, xsph, visc_rate, nb) &
!$omp   private(i, j, cell, o2, o3, seg, nseg, seg_lo, seg_hi, seg_shift, &
!$omp           ic, jc, xi, vi, dr, dv, dvv, gradw, shift, acc_i, xsph_i, drho_i, vmax_i, &
!$omp           r2, r, q, w, f, kq_t, kq_t3, rho_i, pr_i, c_i, vdotr, inv_rho_bar, coef, mu, lam, inv_r2eta, fluid_i)
do i = 1, n
  xi = pos(:, i)
  vi = vel(:, i)
  rho_i = rho(i)
  pr_i = p_over_rho2(i)
  c_i = sound(i)
  fluid_i = kind(i) == kind_fluid
  acc_i = 0.0_wp
  xsph_i = 0.0_wp
  drho_i = 0.0_wp
  vmax_i = 0.0_wp
  if (.not. fluid_i) then
    ! a wall particle with no fluid in its neighbour cells has nothing to gather
    call grid_cell_coords(g, xi, ic)
    if (g%fluid_near(1 + ic(1) + g%nc(1) * (ic(2) + g%nc(2) * ic(3))) == 0) then
      acc(:, i) = 0.0_wp
      drho(i) = 0.0_wp
      xsph(:, i) = 0.0_wp
      visc_rate(i) = 0.0_wp
      cycle
    end if
  end if
  include 'sph_neighbour_loop_begin.inc'
        ! boundary particles interact with fluid particles only
        if (.not. fluid_i .and. kind(j) /= kind_fluid) cycle
        r = sqrt(r2)
        q = r * ker%inv_h
        include 'sph_kernel_eval.inc'
        gradw = f * dr
        dv = vi - vel(:, j)
        ! continuity: d rho_i/dt = sum_j m_j v_ij . grad_i W_ij
        drho_i = drho_i + mass(j) * sum(dv * gradw)
        if (fluid_i) then
          ! viscous terms see the wall's no-slip ghost velocity (vel_visc = vel for fluid)
          dvv = vi - vel_visc(:, j)
          vdotr = sum(dvv * dr)
          inv_r2eta = 1.0_wp / (r2 + prm%eta2)
          inv_rho_bar = 2.0_wp / (rho_i + rho(j))
          ! symmetric pressure term: -sum_j m_j (P_i/rho_i^2 + P_j/rho_j^2) grad_i W_ij
          coef = pr_i + p_over_rho2(j)
          select case (visc_kind)
          case (visc_artificial)
            ! Monaghan (1992): Pi_ij = -alpha c_bar mu_ij / rho_bar for approaching pairs
            if (vdotr < 0.0_wp) then
              mu = ker%h * vdotr * inv_r2eta
              coef = coef - prm%alpha * 0.5_wp * (c_i + sound(j)) * mu * inv_rho_bar
            end if
            acc_i = acc_i - (mass(j) * coef) * gradw
          case default
            ! laminar, Lo & Shao (2002): + sum_j m_j 4 nu0 r_ij.grad W / ((rho_i+rho_j)(r^2+eta^2)) v_ij
            lam = 2.0_wp * prm%nu0 * inv_rho_bar * sum(dr * gradw) * inv_r2eta
            acc_i = acc_i - (mass(j) * coef) * gradw + (mass(j) * lam) * dvv
          end select
          ! XSPH (Monaghan 1989): v_hat_i = -sum_j m_j v_ij W_ij / rho_bar
          xsph_i = xsph_i - (mass(j) * w * inv_rho_bar) * dv
          vmax_i = max(vmax_i, vdotr * inv_r2eta)
        end if
  include 'sph_neighbour_loop_end.inc'
  acc(:, i) = acc_i
  drho(i) = drho_i
  xsph(:, i) = xsph_i
  visc_rate(i) = vmax_i
end do
!$omp end parallel do
