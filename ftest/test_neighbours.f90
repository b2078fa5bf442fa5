!> Pure-Fortran unit checks of the neighbour list (sph_neighbours), run by `meson test`: for random
!> particles in a box periodic along x, with walls in z and (second case) a symmetry plane at
!> y = y_max, every list of grid_update holds exactly the j that a brute-force search over all
!> pairs finds within the list radius (minimum image across the seam; mirror entries: j within
!> the radius of i's reflection), fluid j only for a wall i; and the list is the same after a
!> re-sort of an unchanged state. The list build stores without a branch (a spare last row takes
!> the rejected candidates), so these checks guard it. With fluid_first (shifting with an SPS
!> closure) each part of a fluid i's list is the plain list's, reordered fluid first, each kind
!> in its sweep order (the pair loop takes the shifting's fluid gradient as a partial sum).
program test_neighbours
  use sph_kinds, only: wp, errmsg_len
  use sph_options, only: options_t
  use sph_particles, only: particles_t, particles_alloc, kind_fluid, kind_boundary
  use sph_neighbours, only: grid_t, grid_init, grid_update
  use unit_checks, only: check, failures
  implicit none
  integer :: sym
  do sym = 0, 1
    call run_case(sym)
  end do
  if (failures > 0) error stop 'neighbour list unit checks failed'
  print '(a)', 'all neighbour list unit checks passed'

contains

  subroutine run_case(sym)
    integer, intent(in) :: sym
    integer, parameter :: n = 900
    type(options_t) :: opt
    type(particles_t) :: p
    type(grid_t) :: g, gf
    integer :: ierr, i, j, k, missing, extra, nlist, mirror_bad, order_bad
    character(len=errmsg_len) :: errmsg
    real(wp) :: dr(3), r2, xm(3), cut2
    logical :: want(n), got(n)
    character(len=40) :: label

    label = merge('periodic x, symmetry plane y', 'periodic x                  ', sym == 1)
    opt%dim = 3
    opt%h = 0.013_wp
    opt%periodic = [1, 0, 0]
    opt%domain_min = [0.0_wp, 0.0_wp, 0.0_wp]
    opt%domain_max = [0.2_wp, 0.1_wp, 0.1_wp]
    opt%symmetry_axis = merge(2, 0, sym == 1)
    call particles_alloc(p, 3, n, ierr)
    call check(trim(label) // ': particles allocated', ierr == 0)
    call random_seed(put=[(12345 + 7 * i, i = 1, 64)])
    call random_number(p%pos)
    do i = 1, n
      p%pos(:, i) = opt%domain_min + p%pos(:, i) * (opt%domain_max - opt%domain_min)
      ! a tenth of the particles are walls: their lists hold fluid j only
      p%kind(i) = merge(kind_boundary, kind_fluid, mod(i, 10) == 0)
    end do
    p%rho = 1000.0_wp
    p%mass = 1.0_wp
    call grid_init(g, opt, n, ierr, errmsg)
    call check(trim(label) // ': grid_init', ierr == 0)
    call grid_update(g, p)
    cut2 = g%cut2
    missing = 0; extra = 0; nlist = 0; mirror_bad = 0
    do i = 1, n
      ! normal entries
      want = .false.; got = .false.
      do j = 1, n
        if (j == i) cycle
        if (p%kind(i) /= kind_fluid .and. p%kind(j) /= kind_fluid) cycle
        dr = p%pos(:, i) - p%pos(:, j)
        dr(1) = dr(1) - 0.2_wp * anint(dr(1) / 0.2_wp)
        r2 = sum(dr * dr)
        want(j) = r2 < cut2
      end do
      do k = 1, g%nnb(i)
        got(g%nbr(k, i)) = .true.
      end do
      missing = missing + count(want .and. .not. got)
      extra = extra + count(got .and. .not. want)
      nlist = nlist + g%nnb(i)
      ! mirror entries: j within the radius of i reflected at the plane y = y_max (i itself too)
      want = .false.; got = .false.
      if (sym == 1) then
        xm = p%pos(:, i)
        xm(2) = 2.0_wp * opt%domain_max(2) - xm(2)
        do j = 1, n
          if (p%kind(i) /= kind_fluid .and. p%kind(j) /= kind_fluid) cycle
          dr = xm - p%pos(:, j)
          dr(1) = dr(1) - 0.2_wp * anint(dr(1) / 0.2_wp)
          want(j) = sum(dr * dr) < cut2
        end do
        do k = g%nnb(i) + 1, g%nnb(i) + g%nnb_m(i)
          got(g%nbr(k, i)) = .true.
        end do
      else
        if (g%nnb_m(i) /= 0) mirror_bad = mirror_bad + 1
      end if
      mirror_bad = mirror_bad + count(want .neqv. got)
    end do
    call check(trim(label) // ': every pair within the list radius is listed', missing == 0)
    call check(trim(label) // ': no pair beyond it is listed', extra == 0)
    call check(trim(label) // ': mirror entries are those of the reflection', mirror_bad == 0)
    call check(trim(label) // ': the lists are not empty', nlist > 10 * n)
    ! the same (already sorted) state with fluid-first lists
    call grid_init(gf, opt, n, ierr, errmsg)
    gf%fluid_first = .true.
    call grid_update(gf, p)
    order_bad = 0
    do i = 1, n
      if (gf%nnb(i) /= g%nnb(i) .or. gf%nnb_m(i) /= g%nnb_m(i)) then
        order_bad = order_bad + 1
        cycle
      end if
      if (.not. fluid_first_part(p, g, gf, i, 1, g%nnb(i))) order_bad = order_bad + 1
      if (.not. fluid_first_part(p, g, gf, i, g%nnb(i) + 1, g%nnb(i) + g%nnb_m(i))) order_bad = order_bad + 1
    end do
    call check(trim(label) // ': fluid-first lists are the plain ones, fluid first in sweep order', order_bad == 0)
  end subroutine run_case

  !> Whether entries lo:hi of i's fluid-first list (gf) are those of its plain list (g) with the
  !> fluid ones first, each kind in the plain order (a wall i's list holds fluid only: unchanged).
  logical function fluid_first_part(p, g, gf, i, lo, hi) result(ok)
    type(particles_t), intent(in) :: p
    type(grid_t), intent(in) :: g, gf
    integer, intent(in) :: i, lo, hi
    integer :: expect(hi - lo + 1), nf, k
    nf = 0
    do k = lo, hi
      if (p%kind(g%nbr(k, i)) == kind_fluid) then
        nf = nf + 1
        expect(nf) = g%nbr(k, i)
      end if
    end do
    do k = lo, hi
      if (p%kind(g%nbr(k, i)) /= kind_fluid) then
        nf = nf + 1
        expect(nf) = g%nbr(k, i)
      end if
    end do
    if (p%kind(i) /= kind_fluid) expect = g%nbr(lo:hi, i)
    ok = all(gf%nbr(lo:hi, i) == expect)
  end function fluid_first_part

end program test_neighbours
