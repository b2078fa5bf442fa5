! The frame of the rates routines (sph_forces): the pair walk, the slots and the lane sums.
! tools/gen_specialisations.py fuses into it, at the `!@hook` lines and in table order, the pair
! terms (fortran/terms/) that fortran/specialisations.toml (family rates) switches on, and writes
! their locals' declarations and the OpenMP clauses (`!@omp`). The generated routine declares
! the compile-time constants ndim, kernel_kind, pair_kind and pair_real.
! Gather form: particle i sums over its listed neighbours j (sph_neighbours) and writes only its
! own entries; boundary i lists fluid j only. The threads take chunks of 32 particles in turn (in
! cell order walls, cheap, and fluid, dear, lie in blocks); the result does not depend on the split.
! What the frame gives every term: rho_i, pr_i (P/rho^2), vi (the image's velocity), sgn, sgn2
! (the signs that bring an image's vectors and tensors back into i's frame); per slot k (j =
! jl(k)): drl(k, :) = x_i - x_j, r2l(k); in the pair pass r, q, w, f (= (1/r) dW/dr), drp, gradw =
! f drp, dv = v_i - v_j, dvv (with the velocity the viscous terms see), vdotr = dvv . drp,
! inv_r2eta = 1/(r^2 + eta^2), inv_rho_bar = 2/(rho_i + rho_j); after it t_f, t_w, t_ie (f, w,
! inv_r2eta per slot) and the neighbour fields n_* that the included terms read.
!@ dummies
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
! rk: the pair arithmetic's kind, wp or sp (physics.pair_precision; the walk, the per-particle
! results and the corrected difference's solve stay in wp). 4 lanes in 3D (about a hundred pairs
! per particle); in 2D (about twenty) padding costs more than the vector sums save: one lane
integer, parameter :: rk = pair_real, kk = rk
integer, parameter :: lanes = 1 + (pair_lanes - 1) * (ndim - 2)      ! pair_lanes in 3D, 1 in 2D
!@ shared
real(wp) :: period(ndim), inv_period(ndim), sc
integer :: sa
logical :: walk_seam_rule
!@ locals
integer :: i, j, k, m, image, k_lo, k_hi, a, b
real(rk) :: vi(ndim), drp(ndim), dv(ndim), dvv(ndim), gradw(ndim), sgn(ndim), sgn2(ndim * ndim)
! the pair walk's separations are taken in double precision (sph_pair_walk.inc), then stored in kind rk
real(wp) :: xi(ndim), dr(ndim), r2, img(ndim)
logical :: seam_i, keep
real(rk) :: acc_i(ndim), xsph_i(ndim), drho_i, vmax_i, rho_i, pr_i
real(rk) :: r2p, r, q, w, f, kq_t, kq_t3, vdotr, inv_rho_bar, inv_r2eta, coef
! over a fluid-first list (g%fluid_first) slots 1..m_f hold the fluid neighbours
integer :: m_f, kf_lo, kf_hi, kf_mid
! per-thread scratch of the passes, one slot per list entry, component-major (structure of arrays)
! so that the pair pass reads and writes unit-stride data and the compiler vectorises it; the
! slots past the m pairs, up to a multiple of `lanes`, hold zero-weight padding
integer :: jl(g%max_nb + lanes - 1)
real(rk) :: drl(g%max_nb + lanes - 1, ndim), r2l(g%max_nb + lanes - 1), t_drho(g%max_nb + lanes - 1), &
            t_acc(g%max_nb + lanes - 1, ndim), t_xsph(g%max_nb + lanes - 1, ndim), t_f(g%max_nb + lanes - 1), &
            t_w(g%max_nb + lanes - 1), t_vmax(g%max_nb + lanes - 1), t_ie(g%max_nb + lanes - 1)
! the neighbours' fields gathered into their list slots (the pair pass's only indirect loads);
! n_fluid is 1 for a fluid neighbour, 0 for a wall or a padding slot
real(rk) :: n_vel(g%max_nb + lanes - 1, ndim), n_vvisc(g%max_nb + lanes - 1, ndim), n_mass(g%max_nb + lanes - 1), &
            n_rho(g%max_nb + lanes - 1), n_pr(g%max_nb + lanes - 1), n_vol(g%max_nb + lanes - 1), &
            n_fluid(g%max_nb + lanes - 1), n_sound(g%max_nb + lanes - 1), n_nu_t(g%max_nb + lanes - 1), &
            n_tau(g%max_nb + lanes - 1), n_strain(g%max_nb + lanes - 1)
! The sums over the pairs: `lanes` interleaved partial sums per quantity (slot k feeds lane
! mod(k - 1, lanes) + 1), added in lane order at the end (sum over the lanes). The lanes are
! independent, so the compiler vectorises them, and the order of the additions is fixed in the
! source: the result is the same whatever the vector width (native or portable build) and the
! number of threads. l_t, l_vj, l_gw: lane scratch for the terms' sums.
integer :: k0, l, mp
real(rk) :: l_drho(lanes), l_acc(lanes, ndim), l_xsph(lanes, ndim), l_t(lanes), l_vj(lanes), l_gw(lanes, ndim)
!@ code
period = g%period(1:ndim)
inv_period = g%inv_period(1:ndim)
sa = max(1, g%sym_axis)
sc = g%sym_coord
walk_seam_rule = g%seam_upstream
!@hook setup
!@omp
do i = 1, n
  seam_i = grid_near_seam(g, pos(:, i))
  drho_i = 0.0_rk
  acc_i = 0.0_rk
  xsph_i = 0.0_rk
  vmax_i = 0.0_rk
  rho_i = rho(i)
  pr_i = p_over_rho2(i)
  !@hook start
  ! image 1: i itself over its normal entries; image 2 (near a symmetry plane): i reflected
  ! over its mirror entries, vector results reflected back (sgn)
  do image = 1, merge(2, 1, g%nnb_m(i) > 0)
    include 'sph_pair_walk.inc'
    ! the image's velocity (its normal component reflected)
    vi = vel(:, i) * sgn
    ! a tensor seen from the reflected image changes sign in its (sa, other) components
    do b = 1, ndim
      do a = 1, ndim
        sgn2(a + ndim * (b - 1)) = sgn(a) * sgn(b)
      end do
    end do
    !@hook image
    if (kind(i) == kind_fluid) then
      include 'sph_slots_gather.inc'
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
        vdotr = sum(dvv * drp)
        inv_r2eta = 1.0_rk / (r2p + real(prm%eta2, rk))
        inv_rho_bar = 2.0_rk / (rho_i + n_rho(k))
        ! the pair coefficient of grad W (pressure-like terms), then the slots
        !@hook coef
        !@hook pair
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
      ! terms with a run-time switch, each a loop of its own over the slots, so that the pair
      ! pass above stays branch-free
      !@hook slots
      ! the sums (lanes: see the declarations); lane 1 starts from the running sums (with one lane
      ! the additions are those of a plain loop over the list, image after image); a sign (sgn,
      ! sgn2: +-1) multiplies a sum once, not every term, which is exact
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
      ! the terms' own sums
      !@hook sums
    else
      !@hook boundary
    end if
  end do
  if (kind(i) == kind_fluid) then
    !@hook finish
  else
    !@hook finish_boundary
  end if
  acc(:, i) = acc_i
  xsph(:, i) = xsph_i
  visc_rate(i) = vmax_i
  drho(i) = drho_i
  !@hook store
end do
!$omp end parallel do
