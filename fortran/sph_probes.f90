!> Virtual instruments sampled during a run: ADV-like velocity probes and wave probes.
!>
!> Sampling reads the particles and the cell grid and writes only the probe buffers: it
!> never re-sorts, filters or moves particles and never touches the time step, so a run
!> with probes is bitwise identical to one without. A sample is taken at the end of the
!> first step whose time is at or after each scheduled time t0 + k * interval, and the
!> actual time of that step is recorded (no interpolation; the offset is below one dt).
!>
!> Point queries sweep the 3^dim cells around the point in the cell-sorted order of the last
!> neighbour-list build, with the minimum image on periodic axes: a particle has moved less
!> than the Verlet skin since that build, so every particle within 2h of the point is in
!> those cells (cell side 2h + skin). Near a symmetry plane the mirror images count too.
!>
!> Velocity probe: the Shepard (kernel-normalised) interpolation of the fluid velocity,
!>   u(x) = sum_j V_j W(x - x_j) u_j / sum_j V_j W(x - x_j),  V = m / rho,
!> averaged over the sampling volume (a cylinder with vertical axis, diameter x height; in 2D
!> the x-z rectangle) by a fixed quadrature: 3 Gauss-Legendre points across each side in 2D;
!> in 3D the 7-point disc rule (centre 1/4, six points at sqrt(2/3) R, 1/8 each) times 3 Gauss
!> points in height. Nodes outside the fluid (colour function below 1/2, as for the wave probes)
!> are left out of the average (their share is 1 - coverage); a uniform velocity field is
!> returned to round-off wherever some node is inside.
!>
!> Wave probe (column method by colour function): the free surface at (x[, y]) is the highest
!> z where the kernel colour function c(z) = sum_j V_j W(x - x_j) of the fluid crosses 1/2
!> (interior c ~ 1, and c = 1/2 on the plane bounding a uniformly filled half space). The
!> search starts 2h above the highest free-surface particle of the column (horizontal distance
!> < h), flagged by the particle-divergence criterion div r = -sum_j V_j r_ij^2 F_ij < threshold
!> (interior 2 in 2D, 3 in 3D; Lee et al. 2008), steps down by dx/4 to the first c >= 1/2 and
!> bisects. The colour threshold ignores isolated droplets (one particle gives c ~ 0.3 < 1/2),
!> and, unlike integrating c over the depth, it needs no bed level (the rough bed has none).
!> Optionally the elevations pass a causal second-order Butterworth low-pass (like the
!> instruments' 10 Hz filter) designed for the nominal sampling interval.
module sph_probes
  use, intrinsic :: ieee_arithmetic, only: ieee_value, ieee_quiet_nan
  use sph_kinds, only: wp, max_dim, errmsg_len, pi
  use sph_options, only: options_t
  use sph_particles, only: particles_t, kind_fluid
  use sph_kernels, only: kernel_t, kernel_eval
  use sph_neighbours, only: grid_t, grid_point_images, grid_point_image, grid_point_cells, &
                            grid_point_r2
  implicit none
  private
  public :: probes_t, probes_setup, probes_due, probes_sample, probes_take, free_surface_divergence

  !> Probe positions, sampling schedule, filter state and the buffer of samples not yet taken.
  type probes_t
    integer :: active = 0                    !< 1 after probes_setup with at least one probe
    integer :: dim = 2
    integer :: n_vel = 0, n_wave = 0, n_nodes = 0
    real(wp), allocatable :: vel_at(:,:)     !< (max_dim, n_vel) centres of the sampling volumes
    real(wp), allocatable :: wave_at(:,:)    !< (max_dim, n_wave) horizontal positions (vertical unused)
    real(wp), allocatable :: node_off(:,:)   !< (max_dim, n_nodes) quadrature nodes of the volume
    real(wp), allocatable :: node_w(:)       !< (n_nodes) their weights (sum 1)
    real(wp) :: interval = 0.0_wp            !< sampling interval [s]
    real(wp) :: t0 = 0.0_wp                  !< first scheduled sample time [s]
    integer :: next_k = 0                    !< index of the next scheduled sample
    real(wp) :: threshold = 1.5_wp           !< div r below this flags a free-surface particle
    real(wp) :: dz = 0.0_wp                  !< search step of the column method [m]
    ! low-pass filter (second-order Butterworth); lowpass = 0: off
    real(wp) :: lowpass = 0.0_wp
    real(wp) :: b0 = 1.0_wp, b1 = 0.0_wp, b2 = 0.0_wp, a1 = 0.0_wp, a2 = 0.0_wp
    real(wp), allocatable :: fstate(:,:)     !< (4, n_wave) x(n-1), x(n-2), y(n-1), y(n-2)
    integer, allocatable :: fstarted(:)      !< 1 once a probe's filter has seen a finite sample
    ! samples not yet taken by Python
    integer :: count = 0, capacity = 0
    real(wp), allocatable :: buf_time(:), buf_step(:)
    real(wp), allocatable :: buf_vel(:,:)    !< (dim * n_vel, capacity)
    real(wp), allocatable :: buf_cov(:,:)    !< (n_vel, capacity) share of the volume in the fluid
    real(wp), allocatable :: buf_eta(:,:)    !< (n_wave, capacity) raw elevation
    real(wp), allocatable :: buf_eta_lp(:,:) !< (n_wave, capacity) low-passed elevation
    integer, allocatable :: cand(:)          !< scratch: column particles of a wave probe
  end type probes_t

contains

  !> Defines the probes (replacing earlier ones). vel_xyz and wave_xy hold dim and dim-1
  !> coordinates per probe, probe after probe. Sampling starts at t_start.
  subroutine probes_setup(pr, opt, n_vel, vel_xyz, n_wave, wave_xy, interval, t_start, diameter, height, &
                          lowpass, threshold, ierr, errmsg)
    type(probes_t), intent(inout) :: pr
    type(options_t), intent(in) :: opt
    integer, intent(in) :: n_vel, n_wave
    real(wp), intent(in) :: vel_xyz(:), wave_xy(:), interval, t_start, diameter, height, lowpass, threshold
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    integer :: dim, k, d, nh
    real(wp) :: gl(3), glw(3), disc(2, 7), discw(7), kk, norm, x
    ierr = 0
    errmsg = ''
    dim = opt%dim
    if (n_vel < 0 .or. n_wave < 0 .or. size(vel_xyz) < dim * n_vel .or. size(wave_xy) < (dim - 1) * n_wave) then
      ierr = 1; write (errmsg, '(a,i0,a,i0,a)') 'probes: n_vel = ', n_vel, ', n_wave = ', n_wave, &
        ' must be >= 0 and the coordinate arrays must hold dim (velocity) and dim-1 (wave) values per probe'
      return
    end if
    if (.not. (interval > 0.0_wp .and. interval <= 1.0e3_wp)) then
      ierr = 1; write (errmsg, '(a,es12.5,a)') 'invalid probes.interval = ', interval, ': must lie in (0, 1000] s'
      return
    end if
    if (.not. (diameter >= 0.0_wp .and. diameter <= 1.0_wp .and. height >= 0.0_wp .and. height <= 1.0_wp)) then
      ierr = 1; write (errmsg, '(a,es12.5,a,es12.5,a)') 'invalid probes.volume_diameter = ', diameter, &
        ' or volume_height = ', height, ': must lie in [0, 1] m'
      return
    end if
    if (.not. (lowpass == 0.0_wp .or. (lowpass > 0.0_wp .and. lowpass < 0.5_wp / interval))) then
      ierr = 1; write (errmsg, '(a,es12.5,a,es12.5,a)') 'invalid probes.lowpass_hz = ', lowpass, &
        ': must be 0 (off) or lie in (0, ', 0.5_wp / interval, ') Hz (below the Nyquist frequency)'
      return
    end if
    if (.not. (threshold > 0.0_wp .and. threshold < real(dim, wp))) then
      ierr = 1; write (errmsg, '(a,es12.5,a,i0,a)') 'invalid probes.surface_threshold = ', threshold, &
        ': must lie in (0, ', dim, ') (div r of an interior particle is dim)'
      return
    end if
    call check_inside(opt, 'velocity probe ', vel_xyz, n_vel, dim, ierr, errmsg)
    if (ierr /= 0) return
    call check_inside(opt, 'wave probe ', wave_xy, n_wave, dim - 1, ierr, errmsg)
    if (ierr /= 0) return

    pr%dim = dim
    pr%n_vel = n_vel
    pr%n_wave = n_wave
    pr%interval = interval
    pr%t0 = t_start
    pr%next_k = 0
    pr%threshold = threshold
    pr%dz = 0.25_wp * opt%dx
    if (allocated(pr%vel_at)) deallocate(pr%vel_at, pr%wave_at, pr%node_off, pr%node_w, pr%fstate, pr%fstarted)
    allocate(pr%vel_at(max_dim, max(1, n_vel)), pr%wave_at(max_dim, max(1, n_wave)))
    pr%vel_at = 0.0_wp
    pr%wave_at = 0.0_wp
    do k = 1, n_vel
      pr%vel_at(1:dim, k) = vel_xyz(dim * (k - 1) + 1:dim * k)
    end do
    do k = 1, n_wave
      pr%wave_at(1:dim - 1, k) = wave_xy((dim - 1) * (k - 1) + 1:(dim - 1) * k)
    end do

    ! quadrature of the sampling volume
    gl = [-sqrt(0.6_wp), 0.0_wp, sqrt(0.6_wp)]
    glw = [5.0_wp, 8.0_wp, 5.0_wp] / 18.0_wp
    if (dim == 2) then
      pr%n_nodes = 9
    else
      pr%n_nodes = 21
    end if
    allocate(pr%node_off(max_dim, pr%n_nodes), pr%node_w(pr%n_nodes))
    pr%node_off = 0.0_wp
    if (dim == 2) then
      do nh = 1, 3
        do k = 1, 3
          pr%node_off(1, 3 * (nh - 1) + k) = 0.5_wp * diameter * gl(k)
          pr%node_off(2, 3 * (nh - 1) + k) = 0.5_wp * height * gl(nh)
          pr%node_w(3 * (nh - 1) + k) = glw(k) * glw(nh)
        end do
      end do
    else
      disc(:, 1) = 0.0_wp
      discw(1) = 0.25_wp
      do k = 1, 6
        disc(1, k + 1) = sqrt(2.0_wp / 3.0_wp) * 0.5_wp * diameter * cos(pi * real(k - 1, wp) / 3.0_wp)
        disc(2, k + 1) = sqrt(2.0_wp / 3.0_wp) * 0.5_wp * diameter * sin(pi * real(k - 1, wp) / 3.0_wp)
        discw(k + 1) = 0.125_wp
      end do
      do nh = 1, 3
        do k = 1, 7
          pr%node_off(1:2, 7 * (nh - 1) + k) = disc(:, k)
          pr%node_off(3, 7 * (nh - 1) + k) = 0.5_wp * height * gl(nh)
          pr%node_w(7 * (nh - 1) + k) = discw(k) * glw(nh)
        end do
      end do
    end if

    ! second-order Butterworth by the bilinear transform, pre-warped to the cut-off
    pr%lowpass = lowpass
    pr%b0 = 1.0_wp; pr%b1 = 0.0_wp; pr%b2 = 0.0_wp; pr%a1 = 0.0_wp; pr%a2 = 0.0_wp
    if (lowpass > 0.0_wp) then
      kk = tan(pi * lowpass * interval)
      norm = 1.0_wp / (1.0_wp + sqrt(2.0_wp) * kk + kk * kk)
      pr%b0 = kk * kk * norm
      pr%b1 = 2.0_wp * pr%b0
      pr%b2 = pr%b0
      pr%a1 = 2.0_wp * (kk * kk - 1.0_wp) * norm
      pr%a2 = (1.0_wp - sqrt(2.0_wp) * kk + kk * kk) * norm
    end if
    allocate(pr%fstate(4, max(1, n_wave)), pr%fstarted(max(1, n_wave)))
    pr%fstate = 0.0_wp
    pr%fstarted = 0

    pr%count = 0
    call grow_buffer(pr, 64)
    pr%active = merge(1, 0, n_vel + n_wave > 0)
  end subroutine probes_setup

  !> True when a sample is due at the end of a step at time t.
  pure logical function probes_due(pr, t)
    type(probes_t), intent(in) :: pr
    real(wp), intent(in) :: t
    probes_due = .false.
    if (pr%active /= 1) return
    probes_due = t >= pr%t0 + real(pr%next_k, wp) * pr%interval - 1.0e-12_wp * pr%interval
  end function probes_due

  !> Takes one sample of every probe at the current state and schedules the next one.
  subroutine probes_sample(pr, p, g, ker, t, step)
    type(probes_t), intent(inout) :: pr
    type(particles_t), intent(in) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    real(wp), intent(in) :: t
    integer, intent(in) :: step
    integer :: k, slot, dim
    real(wp) :: v(max_dim), cov, eta
    if (pr%active /= 1) return
    if (pr%count == pr%capacity) call grow_buffer(pr, 2 * pr%capacity)
    dim = pr%dim
    pr%count = pr%count + 1
    slot = pr%count
    pr%buf_time(slot) = t
    pr%buf_step(slot) = real(step, wp)
    do k = 1, pr%n_vel
      call volume_velocity(pr, p, g, ker, pr%vel_at(:, k), v, cov)
      pr%buf_vel(dim * (k - 1) + 1:dim * k, slot) = v(1:dim)
      pr%buf_cov(k, slot) = cov
    end do
    do k = 1, pr%n_wave
      eta = column_elevation(pr, p, g, ker, pr%wave_at(:, k))
      pr%buf_eta(k, slot) = eta
      pr%buf_eta_lp(k, slot) = lowpass_step(pr, k, eta)
    end do
    ! the next scheduled time after t (scheduled times a long step jumped over are skipped)
    do while (pr%t0 + real(pr%next_k, wp) * pr%interval <= t + 1.0e-12_wp * pr%interval)
      pr%next_k = pr%next_k + 1
    end do
  end subroutine probes_sample

  !> Copies the buffered samples out (oldest first) and empties the buffer.
  subroutine probes_take(pr, times, steps, vel, cov, eta, eta_lp, ierr, errmsg)
    type(probes_t), intent(inout) :: pr
    real(wp), intent(inout) :: times(:), steps(:), vel(:), cov(:), eta(:), eta_lp(:)
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    integer :: m, nv, nw
    ierr = 0
    errmsg = ''
    m = pr%count
    nv = pr%dim * pr%n_vel
    nw = pr%n_wave
    if (size(times) < m .or. size(steps) < m .or. size(vel) < nv * m .or. size(cov) < pr%n_vel * m &
        .or. size(eta) < nw * m .or. size(eta_lp) < nw * m) then
      ierr = 1; write (errmsg, '(a,i0,a)') 'probes_take: arrays too small for ', m, ' samples'
      return
    end if
    if (m == 0) return
    times(1:m) = pr%buf_time(1:m)
    steps(1:m) = pr%buf_step(1:m)
    if (nv > 0) then
      vel(1:nv * m) = reshape(pr%buf_vel(1:nv, 1:m), [nv * m])
      cov(1:pr%n_vel * m) = reshape(pr%buf_cov(1:pr%n_vel, 1:m), [pr%n_vel * m])
    end if
    if (nw > 0) then
      eta(1:nw * m) = reshape(pr%buf_eta(1:nw, 1:m), [nw * m])
      eta_lp(1:nw * m) = reshape(pr%buf_eta_lp(1:nw, 1:m), [nw * m])
    end if
    pr%count = 0
  end subroutine probes_take

  !> Divergence of position, div r = -sum_j V_j r_ij^2 F_ij over all particles, at every
  !> particle (free-surface particles have div r well below dim).
  subroutine free_surface_divergence(p, g, ker, divr)
    type(particles_t), intent(in) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    real(wp), intent(out) :: divr(:)
    integer :: i
    !$omp parallel do default(none) shared(p, g, ker, divr) private(i)
    do i = 1, p%n
      divr(i) = point_divergence(p, g, ker, p%pos(:, i))
    end do
    !$omp end parallel do
  end subroutine free_surface_divergence

  ! -- internals -----------------------------------------------------------------------

  !> ierr = 1 if a coordinate of one of the n points (ncoord each, packed) lies outside the
  !> domain on a non-periodic axis; what names the point kind in the message.
  subroutine check_inside(opt, what, xyz, n, ncoord, ierr, errmsg)
    type(options_t), intent(in) :: opt
    character(len=*), intent(in) :: what
    real(wp), intent(in) :: xyz(:)
    integer, intent(in) :: n, ncoord
    integer, intent(out) :: ierr
    character(len=*), intent(inout) :: errmsg
    integer :: k, d
    real(wp) :: x
    ierr = 0
    do k = 1, n
      do d = 1, ncoord
        x = xyz(ncoord * (k - 1) + d)
        if (opt%periodic(d) == 0 .and. .not. (x >= opt%domain_min(d) .and. x <= opt%domain_max(d))) then
          ierr = 1; write (errmsg, '(a,i0,a,i0,a,es12.5,a,es12.5,a,es12.5,a)') what, k - 1, &
            ' coordinate ', d, ' = ', x, ' lies outside the domain [', opt%domain_min(d), ', ', opt%domain_max(d), ']'
          return
        end if
      end do
    end do
  end subroutine check_inside

  subroutine grow_buffer(pr, cap)
    type(probes_t), intent(inout) :: pr
    integer, intent(in) :: cap
    real(wp), allocatable :: t1(:), t2(:), a(:,:), b(:,:), c(:,:), d(:,:)
    integer :: m, nv
    m = pr%count
    nv = pr%dim * pr%n_vel
    allocate(t1(cap), t2(cap), a(max(1, nv), cap), b(max(1, pr%n_vel), cap), c(max(1, pr%n_wave), cap), &
             d(max(1, pr%n_wave), cap))
    if (m > 0) then
      t1(1:m) = pr%buf_time(1:m)
      t2(1:m) = pr%buf_step(1:m)
      a(:, 1:m) = pr%buf_vel(:, 1:m)
      b(:, 1:m) = pr%buf_cov(:, 1:m)
      c(:, 1:m) = pr%buf_eta(:, 1:m)
      d(:, 1:m) = pr%buf_eta_lp(:, 1:m)
    end if
    call move_alloc(t1, pr%buf_time)
    call move_alloc(t2, pr%buf_step)
    call move_alloc(a, pr%buf_vel)
    call move_alloc(b, pr%buf_cov)
    call move_alloc(c, pr%buf_eta)
    call move_alloc(d, pr%buf_eta_lp)
    pr%capacity = cap
  end subroutine grow_buffer

  !> Filtered value of wave probe k for the new raw sample x (NaN passes through, state kept).
  real(wp) function lowpass_step(pr, k, x) result(y)
    type(probes_t), intent(inout) :: pr
    integer, intent(in) :: k
    real(wp), intent(in) :: x
    y = x
    if (pr%lowpass <= 0.0_wp .or. .not. (abs(x) <= huge(1.0_wp))) return
    if (pr%fstarted(k) == 0) then
      pr%fstate(:, k) = x      ! start at rest at the first value: no start-up transient
      pr%fstarted(k) = 1
    end if
    associate (s => pr%fstate(:, k))
      y = pr%b0 * x + pr%b1 * s(1) + pr%b2 * s(2) - pr%a1 * s(3) - pr%a2 * s(4)
      s(2) = s(1); s(1) = x
      s(4) = s(3); s(3) = y
    end associate
  end function lowpass_step

  !> Volume-averaged velocity at centre x and the share of the volume inside the fluid.
  subroutine volume_velocity(pr, p, g, ker, x, v, cov)
    type(probes_t), intent(in) :: pr
    type(particles_t), intent(in) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    real(wp), intent(in) :: x(max_dim)
    real(wp), intent(out) :: v(max_dim), cov
    integer :: n
    real(wp) :: den, num(max_dim), xn(max_dim)
    v = 0.0_wp
    cov = 0.0_wp
    do n = 1, pr%n_nodes
      xn = x + pr%node_off(:, n)
      call point_shepard(p, g, ker, xn, den, num)
      ! a node counts where it lies inside the fluid by the surface criterion of the wave probes
      if (den >= 0.5_wp) then
        v = v + pr%node_w(n) * num / den
        cov = cov + pr%node_w(n)
      end if
    end do
    if (cov > 0.0_wp) then
      v = v / cov
    else
      v = ieee_value(1.0_wp, ieee_quiet_nan)
    end if
  end subroutine volume_velocity

  !> Free-surface elevation at horizontal position x by the colour-function column method.
  real(wp) function column_elevation(pr, p, g, ker, x) result(eta)
    type(probes_t), intent(inout) :: pr
    type(particles_t), intent(in) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    real(wp), intent(in) :: x(max_dim)
    integer :: i, d, nc, k, it, vz
    real(wp) :: r2, dd, zmax, zmin, ztop, z, zlo, zhi, xq(max_dim), den, num(max_dim), h
    logical :: flagged

    eta = ieee_value(1.0_wp, ieee_quiet_nan)
    vz = pr%dim
    h = ker%h
    if (.not. allocated(pr%cand)) allocate(pr%cand(256))
    ! fluid particles of the column (horizontal distance < h)
    nc = 0
    zmax = -huge(1.0_wp)
    zmin = huge(1.0_wp)
    do i = 1, p%n
      if (p%kind(i) /= kind_fluid) cycle
      r2 = 0.0_wp
      do d = 1, vz - 1
        dd = x(d) - p%pos(d, i)
        dd = dd - g%period(d) * anint(dd * g%inv_period(d))
        r2 = r2 + dd * dd
      end do
      if (r2 >= h * h) cycle
      nc = nc + 1
      if (nc > size(pr%cand)) call grow_int(pr%cand)
      pr%cand(nc) = i
      zmax = max(zmax, p%pos(vz, i))
      zmin = min(zmin, p%pos(vz, i))
    end do
    if (nc == 0) return
    ! the highest free-surface particle of the column starts the search
    ztop = -huge(1.0_wp)
    do k = 1, nc
      i = pr%cand(k)
      if (p%pos(vz, i) <= ztop) cycle
      flagged = point_divergence(p, g, ker, p%pos(:, i)) < pr%threshold
      if (flagged) ztop = p%pos(vz, i)
    end do
    if (ztop == -huge(1.0_wp)) ztop = zmax
    xq = x
    z = min(ztop + 2.0_wp * h, g%origin(vz) + real(g%nc(vz), wp) / g%inv_cell(vz))
    zhi = z
    do
      xq(vz) = z
      call point_shepard(p, g, ker, xq, den, num)
      if (den >= 0.5_wp) exit
      zhi = z
      z = z - pr%dz
      if (z < zmin - 2.0_wp * h) return   ! no fluid column here
    end do
    zlo = z
    if (zhi == zlo) then
      eta = zlo
      return
    end if
    do it = 1, 40
      if (zhi - zlo < 1.0e-7_wp * pr%dz) exit
      xq(vz) = 0.5_wp * (zlo + zhi)
      call point_shepard(p, g, ker, xq, den, num)
      if (den >= 0.5_wp) then
        zlo = xq(vz)
      else
        zhi = xq(vz)
      end if
    end do
    eta = 0.5_wp * (zlo + zhi)
  end function column_elevation

  subroutine grow_int(a)
    integer, allocatable, intent(inout) :: a(:)
    integer, allocatable :: b(:)
    allocate(b(2 * size(a)))
    b(1:size(a)) = a
    call move_alloc(b, a)
  end subroutine grow_int

  !> Shepard sums at point x over the fluid: den = sum V W, num = sum V W u (mirror images
  !> near a symmetry plane carry the reflected normal velocity).
  subroutine point_shepard(p, g, ker, x, den, num)
    type(particles_t), intent(in) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    real(wp), intent(in) :: x(max_dim)
    real(wp), intent(out) :: den, num(max_dim)
    real(wp) :: xi(max_dim), vj(max_dim), r2, w, f, vw, sgn
    integer :: image, j, cells(27), ncells, c
    den = 0.0_wp
    num = 0.0_wp
    do image = 1, grid_point_images(g, x, ker%h)
      call grid_point_image(g, x, image, xi, sgn)
      call grid_point_cells(g, xi, cells, ncells)
      do c = 1, ncells
        do j = g%cell_start(cells(c)), g%cell_start(cells(c) + 1) - 1
          if (p%kind(j) /= kind_fluid) cycle
          r2 = grid_point_r2(g, xi, p%pos(:, j), p%dim)
          if (r2 >= ker%support2) cycle
          call kernel_eval(ker, sqrt(r2), w, f)
          vw = p%mass(j) / p%rho(j) * w
          vj = 0.0_wp
          vj(1:p%dim) = p%vel(:, j)
          if (image == 2) vj(g%sym_axis) = sgn * vj(g%sym_axis)
          den = den + vw
          num = num + vw * vj
        end do
      end do
    end do
  end subroutine point_shepard

  !> div r = -sum_j V_j r^2 F(r) at point x over all particles (fluid and boundary).
  real(wp) function point_divergence(p, g, ker, x) result(divr)
    type(particles_t), intent(in) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    real(wp), intent(in) :: x(:)
    real(wp) :: xi(max_dim), x3(max_dim), r2, w, f, sgn
    integer :: image, j, cells(27), ncells, c
    divr = 0.0_wp
    x3 = 0.0_wp
    x3(1:p%dim) = x(1:p%dim)
    do image = 1, grid_point_images(g, x3, ker%h)
      call grid_point_image(g, x3, image, xi, sgn)
      call grid_point_cells(g, xi, cells, ncells)
      do c = 1, ncells
        do j = g%cell_start(cells(c)), g%cell_start(cells(c) + 1) - 1
          r2 = grid_point_r2(g, xi, p%pos(:, j), p%dim)
          if (r2 >= ker%support2 .or. r2 == 0.0_wp) cycle
          call kernel_eval(ker, sqrt(r2), w, f)
          divr = divr - p%mass(j) / p%rho(j) * r2 * f
        end do
      end do
    end do
  end function point_divergence

end module sph_probes
