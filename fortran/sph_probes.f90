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
!>
!> Pressure probe: the Shepard interpolation of the fluid pressure at a point,
!>   p(x) = sum_j V_j W(x - x_j) p_j / sum_j V_j W(x - x_j),
!> with the colour c(x) = sum_j V_j W beside it (NaN pressure where c < 1/2: outside the fluid).
!>
!> Probe kinds. Every probe has a kind (probe_velocity, probe_wave, probe_pressure), a position
!> (probe_coords of them) and a row of probe_values values in each sample; the samples of all
!> probes share one buffer, a column block per probe in the order of the definition. The
!> Python declaration of each kind (sphysics_rough.probes.PROBE_KINDS) names the values; adding
!> a kind is its code, its counts in probe_coords / probe_values, its case in probes_sample
!> and its sampling routine here, and its declaration there.
module sph_probes
  use, intrinsic :: ieee_arithmetic, only: ieee_value, ieee_quiet_nan
  use sph_kinds, only: wp, max_dim, errmsg_len, pi
  ! the probe codes (and names), from the core manifest
  use sph_manifest, only: probe_velocity, probe_wave, probe_pressure, probe_kind_names
  use sph_options, only: options_t
  use sph_particles, only: particles_t, kind_fluid
  use sph_kernels, only: kernel_t, kernel_eval
  use sph_transport, only: transport_t, transport_sum_disjoint
  use sph_neighbours, only: grid_t, grid_point_images, grid_point_image, grid_point_cells, &
                            grid_point_r2
  implicit none
  private
  public :: probes_t, probes_setup, probes_due, probes_sample, probes_take, free_surface_divergence
  public :: probe_velocity, probe_wave, probe_pressure, probe_coords, probe_values

  !> Probe kinds (sphysics_rough.probes.PROBE_KINDS declares the same codes).

  !> Probe positions, sampling schedule, filter state and the buffer of samples not yet taken.
  type probes_t
    integer :: active = 0                    !< 1 after probes_setup with at least one probe
    integer :: dim = 2
    integer :: n = 0, n_nodes = 0
    integer :: n_cols = 0                    !< values per sample row (all probes)
    integer, allocatable :: kind(:)          !< (n) probe kind
    integer, allocatable :: col(:)           !< (n) first column of the probe's values in a sample row
    !> (n) 1 where this process samples the probe: all in one process; in a decomposed run the rank
    !> whose slab holds the probe (its particles there, with the halo, are all the probe reads)
    integer, allocatable :: here(:)
    real(wp), allocatable :: at(:,:)         !< (max_dim, n) position (a wave probe: horizontal only)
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
    real(wp), allocatable :: fstate(:,:)     !< (4, n) x(n-1), x(n-2), y(n-1), y(n-2) (wave probes)
    integer, allocatable :: fstarted(:)      !< (n) 1 once a probe's filter has seen a finite sample
    ! samples not yet taken by Python
    integer :: count = 0, capacity = 0
    real(wp), allocatable :: buf_time(:), buf_step(:)
    real(wp), allocatable :: buf(:,:)        !< (n_cols, capacity) the probes' values, probe after probe
  end type probes_t

contains

  !> Coordinates of a probe's position: a point (dim) or a horizontal position (dim - 1); 0: no such kind.
  pure integer function probe_coords(kind, dim)
    integer, intent(in) :: kind, dim
    select case (kind)
    case (probe_velocity, probe_pressure)
      probe_coords = dim
    case (probe_wave)
      probe_coords = dim - 1
    case default
      probe_coords = 0
    end select
  end function probe_coords

  !> Values a probe of this kind records per sample: velocity dim components and the coverage;
  !> wave the raw and low-passed elevation; pressure the pressure and the colour. 0: no such kind.
  pure integer function probe_values(kind, dim)
    integer, intent(in) :: kind, dim
    select case (kind)
    case (probe_velocity)
      probe_values = dim + 1
    case (probe_wave, probe_pressure)
      probe_values = 2
    case default
      probe_values = 0
    end select
  end function probe_values

  !> Defines the probes (replacing earlier ones): n probes of the given kinds, probe k at
  !> xyz(max_dim*(k-1)+1 : max_dim*(k-1)+probe_coords(kind(k))). Sampling starts at t_start.
  !> n_cols: the values per sample row, probe after probe (probe_values each).
  subroutine probes_setup(pr, opt, n, kinds, xyz, interval, t_start, diameter, height, &
                          lowpass, threshold, n_cols, ierr, errmsg)
    type(probes_t), intent(inout) :: pr
    type(options_t), intent(in) :: opt
    integer, intent(in) :: n
    integer, intent(in) :: kinds(:)
    real(wp), intent(in) :: xyz(:), interval, t_start, diameter, height, lowpass, threshold
    integer, intent(out) :: n_cols
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    integer :: dim, k, d, nh
    real(wp) :: gl(3), glw(3), disc(2, 7), discw(7), kk, norm, x
    ierr = 0
    errmsg = ''
    n_cols = 0
    dim = opt%dim
    if (n < 0 .or. size(kinds) < n .or. size(xyz) < max_dim * n) then
      ierr = 1; write (errmsg, '(a,i0,a)') 'probes: n = ', n, &
        ' must be >= 0, with a kind and max_dim coordinates per probe'
      return
    end if
    do k = 1, n
      if (probe_values(kinds(k), dim) == 0) then
        ierr = 1; write (errmsg, '(a,i0,a,i0,a)') 'probes: probe ', k - 1, ' has kind ', kinds(k), &
          ': must be 1 (velocity), 2 (wave) or 3 (pressure)'
        return
      end if
    end do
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
    call check_inside(opt, n, kinds, xyz, ierr, errmsg)
    if (ierr /= 0) return

    pr%dim = dim
    pr%n = n
    pr%interval = interval
    pr%t0 = t_start
    pr%next_k = 0
    pr%threshold = threshold
    pr%dz = 0.25_wp * opt%dx
    if (allocated(pr%at)) deallocate(pr%at, pr%kind, pr%col, pr%here, pr%node_off, pr%node_w, pr%fstate, pr%fstarted)
    allocate(pr%at(max_dim, max(1, n)), pr%kind(max(1, n)), pr%col(max(1, n)), pr%here(max(1, n)))
    pr%here = 1
    pr%at = 0.0_wp
    pr%kind = 0
    pr%col = 1
    do k = 1, n
      pr%kind(k) = kinds(k)
      pr%col(k) = n_cols + 1
      n_cols = n_cols + probe_values(kinds(k), dim)
      d = probe_coords(kinds(k), dim)
      pr%at(1:d, k) = xyz(max_dim * (k - 1) + 1:max_dim * (k - 1) + d)
    end do
    pr%n_cols = n_cols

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
    allocate(pr%fstate(4, max(1, n)), pr%fstarted(max(1, n)))
    pr%fstate = 0.0_wp
    pr%fstarted = 0

    pr%count = 0
    pr%capacity = 0
    if (allocated(pr%buf)) deallocate(pr%buf, pr%buf_time, pr%buf_step)
    call grow_buffer(pr, 64)
    pr%active = merge(1, 0, n > 0)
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
  !> tr: the ranks of a decomposed run (each probe sampled where it is, the row then summed).
  subroutine probes_sample(pr, p, g, ker, t, step, tr)
    type(probes_t), intent(inout) :: pr
    type(particles_t), intent(in) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    real(wp), intent(in) :: t
    integer, intent(in) :: step
    type(transport_t), intent(in), optional :: tr
    integer :: k, slot, dim, c
    real(wp) :: v(max_dim), cov, eta, press, colour
    if (pr%active /= 1) return
    if (pr%count == pr%capacity) call grow_buffer(pr, 2 * pr%capacity)
    dim = pr%dim
    pr%count = pr%count + 1
    slot = pr%count
    pr%buf_time(slot) = t
    pr%buf_step(slot) = real(step, wp)
    ! every probe on its own (its own columns and filter memory): in parallel, the same values on
    ! any number of threads; the slow ones (many quadrature nodes, column searches) spread by dynamic
    !$omp parallel do schedule(dynamic, 1) private(c, v, cov, eta, press, colour)
    do k = 1, pr%n
      c = pr%col(k)
      if (pr%here(k) == 0) then   ! another rank's probe: zeros, so that the sum over ranks is its value
        pr%buf(c:c + probe_values(pr%kind(k), dim) - 1, slot) = 0.0_wp
        cycle
      end if
      select case (pr%kind(k))
      case (probe_velocity)
        call volume_velocity(pr, p, g, ker, pr%at(:, k), v, cov)
        pr%buf(c:c + dim - 1, slot) = v(1:dim)
        pr%buf(c + dim, slot) = cov
      case (probe_wave)
        eta = column_elevation(pr, p, g, ker, pr%at(:, k))
        pr%buf(c, slot) = eta
      case (probe_pressure)
        call point_pressure(p, g, ker, pr%at(:, k), press, colour)
        pr%buf(c, slot) = press
        pr%buf(c + 1, slot) = colour
      end select
    end do
    !$omp end parallel do
    if (present(tr)) call transport_sum_disjoint(tr, pr%buf(1:pr%n_cols, slot))
    ! the wave probes' low-pass filters, on every rank (their memory is the same everywhere)
    do k = 1, pr%n
      if (pr%kind(k) == probe_wave) pr%buf(pr%col(k) + 1, slot) = lowpass_step(pr, k, pr%buf(pr%col(k), slot))
    end do
    ! the next scheduled time after t (scheduled times a long step jumped over are skipped)
    do while (pr%t0 + real(pr%next_k, wp) * pr%interval <= t + 1.0e-12_wp * pr%interval)
      pr%next_k = pr%next_k + 1
    end do
  end subroutine probes_sample

  !> Copies the buffered samples out (oldest first) and empties the buffer: times, steps and
  !> values (n_cols per sample, sample after sample).
  subroutine probes_take(pr, times, steps, values, ierr, errmsg)
    type(probes_t), intent(inout) :: pr
    real(wp), intent(inout) :: times(:), steps(:), values(:)
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    integer :: m, nc
    ierr = 0
    errmsg = ''
    m = pr%count
    nc = pr%n_cols
    if (size(times) < m .or. size(steps) < m .or. size(values) < nc * m) then
      ierr = 1; write (errmsg, '(a,i0,a)') 'probes_take: arrays too small for ', m, ' samples'
      return
    end if
    if (m == 0) return
    times(1:m) = pr%buf_time(1:m)
    steps(1:m) = pr%buf_step(1:m)
    if (nc > 0) values(1:nc * m) = reshape(pr%buf(1:nc, 1:m), [nc * m])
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

  !> ierr = 1 if a coordinate of one of the n probes lies outside the domain on a non-periodic axis.
  subroutine check_inside(opt, n, kinds, xyz, ierr, errmsg)
    type(options_t), intent(in) :: opt
    integer, intent(in) :: n, kinds(:)
    real(wp), intent(in) :: xyz(:)
    integer, intent(out) :: ierr
    character(len=*), intent(inout) :: errmsg
    integer :: k, d
    real(wp) :: x
    ierr = 0
    do k = 1, n
      do d = 1, probe_coords(kinds(k), opt%dim)
        x = xyz(max_dim * (k - 1) + d)
        if (opt%periodic(d) == 0 .and. .not. (x >= opt%domain_min(d) .and. x <= opt%domain_max(d))) then
          ! (the probe's index among those of its kind, as the case lists them)
          ierr = 1; write (errmsg, '(a,a,i0,a,i0,a,es12.5,a,es12.5,a,es12.5,a)') trim(probe_kind_names(kinds(k))), &
            ' probe ', count(kinds(1:k - 1) == kinds(k)), ' coordinate ', d, ' = ', x, &
            ' lies outside the domain [', opt%domain_min(d), ', ', opt%domain_max(d), ']'
          return
        end if
      end do
    end do
  end subroutine check_inside

  subroutine grow_buffer(pr, cap)
    type(probes_t), intent(inout) :: pr
    integer, intent(in) :: cap
    real(wp), allocatable :: t1(:), t2(:), a(:,:)
    integer :: m
    m = pr%count
    allocate(t1(cap), t2(cap), a(max(1, pr%n_cols), cap))
    if (m > 0) then
      t1(1:m) = pr%buf_time(1:m)
      t2(1:m) = pr%buf_step(1:m)
      a(:, 1:m) = pr%buf(:, 1:m)
    end if
    call move_alloc(t1, pr%buf_time)
    call move_alloc(t2, pr%buf_step)
    call move_alloc(a, pr%buf)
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
    type(probes_t), intent(in) :: pr
    type(particles_t), intent(in) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    real(wp), intent(in) :: x(max_dim)
    integer :: i, d, nc, k, it, vz
    real(wp) :: r2, dd, zmax, zmin, ztop, z, zlo, zhi, xq(max_dim), den, num(max_dim), h
    logical :: flagged
    integer, allocatable :: cand(:)

    eta = ieee_value(1.0_wp, ieee_quiet_nan)
    vz = pr%dim
    h = ker%h
    allocate(cand(256))   ! (per call: the probes are sampled in parallel)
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
      if (nc > size(cand)) call grow_int(cand)
      cand(nc) = i
      zmax = max(zmax, p%pos(vz, i))
      zmin = min(zmin, p%pos(vz, i))
    end do
    if (nc == 0) return
    ! the highest free-surface particle of the column starts the search
    ztop = -huge(1.0_wp)
    do k = 1, nc
      i = cand(k)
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
  !> near a symmetry plane carry the reflected normal velocity) and, if asked for,
  !> press_sum = sum V W p.
  subroutine point_shepard(p, g, ker, x, den, num, press_sum)
    type(particles_t), intent(in) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    real(wp), intent(in) :: x(max_dim)
    real(wp), intent(out) :: den, num(max_dim)
    real(wp), intent(out), optional :: press_sum
    real(wp) :: xi(max_dim), vj(max_dim), r2, w, f, vw, sgn
    integer :: image, j, cells(27), ncells, c
    den = 0.0_wp
    num = 0.0_wp
    if (present(press_sum)) press_sum = 0.0_wp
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
          if (present(press_sum)) press_sum = press_sum + vw * p%press(j)
        end do
      end do
    end do
  end subroutine point_shepard

  !> Shepard-interpolated fluid pressure at point x and the colour sum_j V_j W (pressure NaN
  !> where the colour is below 1/2: the point lies outside the fluid).
  subroutine point_pressure(p, g, ker, x, press, colour)
    type(particles_t), intent(in) :: p
    type(grid_t), intent(in) :: g
    type(kernel_t), intent(in) :: ker
    real(wp), intent(in) :: x(max_dim)
    real(wp), intent(out) :: press, colour
    real(wp) :: num(max_dim), press_sum
    call point_shepard(p, g, ker, x, colour, num, press_sum)
    if (colour >= 0.5_wp) then
      press = press_sum / colour
    else
      press = ieee_value(1.0_wp, ieee_quiet_nan)
    end if
  end subroutine point_pressure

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
