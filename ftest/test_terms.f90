!> Pure-Fortran unit checks of the pair terms (fortran/terms/), run by `meson test`: each term alone,
!> in the rates frame (the generated probe sph_rates_probe, 2D Wendland), over a jittered patch of
!> fluid above a row of walls, against the pair sum written out plainly here over every pair within
!> the support (no neighbour list): the rates a term does not write must stay zero. Tolerance:
!> 100 eps of the sum of the pair terms' magnitudes (the sums run in another order).
program test_terms
  use sph_kinds, only: wp, pi, errmsg_len
  use sph_options, only: options_t, kernel_wendland
  use sph_particles, only: particles_t, particles_alloc, kind_fluid, kind_boundary
  use sph_kernels, only: kernel_t, kernel_init
  use sph_neighbours, only: grid_t, grid_init, grid_update
  use sph_forces, only: pair_params_t
  use sph_rates_probe, only: rates_probe
  use unit_checks, only: check, failures
  implicit none
  integer, parameter :: nx = 8, nz = 7, n = nx * (nz + 1)
  real(wp), parameter :: dx = 0.01_wp, h = 1.3_wp * dx, rho0 = 1000.0_wp, c0 = 20.0_wp, g_z = 9.81_wp
  type(options_t) :: opt
  type(particles_t) :: p
  type(grid_t) :: g
  type(kernel_t) :: ker
  type(pair_params_t) :: prm
  character(len=errmsg_len) :: errmsg
  character(len=24), parameter :: probes(6) = [character(len=24) :: 'continuity', 'pressure_symmetric', &
    'viscosity_laminar', 'viscosity_morris', 'density_diffusion', 'boundary_continuity']
  integer :: ierr, i, t

  call make_patch()
  prm%eta2 = (0.1_wp * h)**2
  prm%nu0 = 1.0e-3_wp
  prm%delta = 0.1_wp
  prm%delta_h_c0 = prm%delta * h * c0
  prm%rho0_g_over_c2 = rho0 * g_z / c0**2
  do t = 1, size(probes)
    call rates_probe(trim(probes(t)), p, g, ker, prm, ierr)
    call check(trim(probes(t)) // ': the probe exists', ierr == 0)
    call compare(trim(probes(t)))
  end do
  call rates_probe('no_such_term', p, g, ker, prm, ierr)
  call check('an unknown probe name is refused (ierr = 1)', ierr == 1)
  if (failures > 0) error stop 'pair term unit checks failed'
  print '(a)', 'all pair term unit checks passed'

contains

  !> nx x nz fluid particles on a lattice jittered by up to dx/5, a row of walls below, random
  !> velocities (the walls' viscous velocity another one, as a ghost velocity), densities and pressures.
  subroutine make_patch()
    integer :: ix, iz, k
    real(wp) :: jitter(2), u(3)
    opt%dim = 2
    opt%h = h
    opt%dx = dx
    opt%domain_min(1:2) = [-0.05_wp, -0.05_wp]
    opt%domain_max(1:2) = [0.15_wp, 0.15_wp]
    call particles_alloc(p, 2, n, ierr)
    call random_seed(put=[(4242 + 3 * k, k = 1, 64)])
    k = 0
    do iz = 0, nz
      do ix = 1, nx
        k = k + 1
        call random_number(jitter)
        call random_number(u)
        p%pos(:, k) = dx * [real(ix, wp), real(iz, wp)]
        p%kind(k) = merge(kind_boundary, kind_fluid, iz == 0)
        if (iz > 0) p%pos(:, k) = p%pos(:, k) + 0.2_wp * dx * (2.0_wp * jitter - 1.0_wp)
        p%vel(:, k) = 0.3_wp * (2.0_wp * u(1:2) - 1.0_wp)
        p%rho(k) = rho0 * (1.0_wp + 0.01_wp * (2.0_wp * u(3) - 1.0_wp))
      end do
    end do
    p%vel_visc = p%vel
    where (spread(p%kind == kind_boundary, 1, 2)) p%vel_visc = -p%vel
    p%mass = rho0 * dx * dx
    p%p_over_rho2 = c0**2 * (p%rho - rho0) / p%rho**2
    p%sound = c0
    call kernel_init(ker, kernel_wendland, 2, h, ierr, errmsg)
    call check('kernel_init', ierr == 0)
    call grid_init(g, opt, n, ierr, errmsg)
    call check('grid_init', ierr == 0)
    call grid_update(g, p)
    ! the volumes m / rho that forces_compute caches before the pair loop
    p%rwork(2 * n + 1:3 * n) = p%mass / p%rho
  end subroutine make_patch

  !> The term's rates of every particle against the plain pair sum over all pairs in the support.
  subroutine compare(term)
    character(len=*), intent(in) :: term
    real(wp) :: want(3), scale, got(3), worst
    integer :: bad
    bad = 0
    worst = 0.0_wp
    do i = 1, n
      call brute_force(term, i, want, scale)
      got = [p%acc(:, i), p%drho(i)]
      if (any(abs(got - want) > 100.0_wp * epsilon(1.0_wp) * scale)) bad = bad + 1
      if (scale > 0.0_wp) worst = max(worst, maxval(abs(got - want)) / scale)
    end do
    print '(a,a,a,es9.2)', '     ', term, ': largest difference / sum of |pair terms| = ', worst
    call check(term // ': every particle''s rates = the brute-force pair sum', bad == 0)
  end subroutine compare

  !> sum_j of the term's pair contribution to (dv_i/dt, d rho_i/dt), and the sum of their magnitudes.
  subroutine brute_force(term, i, want, scale)
    character(len=*), intent(in) :: term
    integer, intent(in) :: i
    real(wp), intent(out) :: want(3), scale
    real(wp) :: rij(2), r, q, f, c(3), vij(2), vvij(2), rdotgw, rho_i, rho_j, m_j
    integer :: j
    want = 0.0_wp
    scale = 0.0_wp
    do j = 1, n
      rij = p%pos(:, i) - p%pos(:, j)
      r = sqrt(sum(rij**2))
      ! a wall's list holds fluid neighbours only; outside 2h every term is zero
      if (j == i .or. r >= 2.0_wp * h .or. (p%kind(i) /= kind_fluid .and. p%kind(j) /= kind_fluid)) cycle
      ! Wendland C2 in 2D: W = 7/(4 pi h^2) (1 - q/2)^4 (2q + 1), F = (1/r) dW/dr
      q = r / h
      f = -5.0_wp * 7.0_wp / (4.0_wp * pi * h**4) * (1.0_wp - 0.5_wp * q)**3
      vij = p%vel(:, i) - p%vel(:, j)
      vvij = p%vel(:, i) - p%vel_visc(:, j)
      rdotgw = f * r * r
      rho_i = p%rho(i)
      rho_j = p%rho(j)
      m_j = p%mass(j)
      c = 0.0_wp
      if (p%kind(i) == kind_fluid) then
        select case (term)
        case ('continuity')
          c(3) = m_j * sum(vij * f * rij)
        case ('pressure_symmetric')
          c(1:2) = -m_j * (p%p_over_rho2(i) + p%p_over_rho2(j)) * f * rij
        case ('viscosity_laminar')
          ! Lo & Shao (2002): m_j 4 nu0 r.grad W / ((rho_i + rho_j)(r^2 + eta^2)) v_ij
          c(1:2) = m_j * 4.0_wp * prm%nu0 * rdotgw / ((rho_i + rho_j) * (r * r + prm%eta2)) * vvij
        case ('viscosity_morris')
          ! Morris et al. (1997): m_j (mu_i + mu_j) / (rho_i rho_j) r.grad W / (r^2 + eta^2) v_ij, mu = rho nu0
          c(1:2) = m_j * prm%nu0 * (rho_i + rho_j) / (rho_i * rho_j) * rdotgw / (r * r + prm%eta2) * vvij
        case ('density_diffusion')
          ! fluid j only: delta h c0 2 (rho_j - rho_i - rho0 g (z_i - z_j) / c0^2) r_ji.grad W / (r^2 + eta^2) V_j
          if (p%kind(j) == kind_fluid) c(3) = prm%delta_h_c0 * 2.0_wp * (rho_j - rho_i - prm%rho0_g_over_c2 * rij(2)) &
                                              * (-rdotgw) / (r * r + prm%eta2) * m_j / rho_j
        end select
      else if (term == 'boundary_continuity') then
        c(3) = m_j * sum(vij * f * rij)
      end if
      want = want + c
      scale = scale + maxval(abs(c))
    end do
  end subroutine brute_force

end program test_terms
