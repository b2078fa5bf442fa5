!> Verlet neighbour list on top of a cell-linked list: cells of side >= 2h + skin,
!> particles sorted by cell.
!>
!> After grid_bin, particles of cell c are p(cell_start(c) : cell_start(c+1)-1), so a
!> neighbour sweep reads contiguous memory. Periodic axes wrap cells with a minimum-image
!> shift (at least three cells per periodic axis, so no cell is visited twice).
!>
!> The sweep stores, for every particle i, the j with |r_ij| < 2h + skin (fluid i: all j;
!> boundary i: fluid j only). The pair loops reuse this list, testing |r_ij| < 2h themselves,
!> until some particle has moved more than 0.49 skin since the build (grid_update checks this
!> at every stage): then no pair can have come from beyond 2h + skin to within 2h, so every
!> pair with r < 2h is found at every stage. Particles are re-sorted only at a rebuild.
!> Pair loops apply the minimum image themselves near a periodic seam (grid_near_seam),
!> so wrapping particles between rebuilds needs no rebuild.
!>
!> The loop bodies walk the list through one snippet, sph_pair_walk.inc (inlined into the
!> generated specialisations): images, the minimum image, upstream's seam rule and the support
!> cut are applied there and nowhere else.
!>
!> A symmetry (free-slip) plane is treated by mirror images: for a particle i near the plane,
!> the list also holds the j whose mirror image lies within 2h + skin of i (i itself included),
!> stored after its normal entries (nnb_m(i) of them). Pair loops evaluate these with i
!> reflected (position and normal velocity) and reflect the vector results back, which is the
!> pair term of i with the mirrored particle.
module sph_neighbours
  use sph_kinds, only: wp, max_dim, errmsg_len
  use sph_options, only: options_t
  use sph_particles, only: particles_t, particles_permute, kind_fluid
  implicit none
  private
  public :: grid_t, grid_init, grid_update, grid_cell_coords, grid_near_seam, grid_image, grid_seam_pair_kept, list_fluid_first
  public :: grid_restore_list, grid_resize, grid_max_displacement2
  public :: grid_point_images, grid_point_image, grid_point_cells, grid_point_r2

  !> Skin of the Verlet list as a fraction of the support 2h: 10 % gives ~21 % (2D) extra
  !> candidates against a rebuild only every skin/2 of motion.
  real(wp), parameter :: skin_fraction = 0.1_wp
  !> First guess of the list slots per particle (grown on overflow).
  integer, parameter :: max_nb_initial(2:3) = [48, 160]

  !> The cell grid and the cell-sorted order of the particles.
  type grid_t
    integer :: dim = 2
    integer :: nc(max_dim) = 1              !< cells per axis
    integer :: periodic(max_dim) = 0
    real(wp) :: origin(max_dim) = 0.0_wp
    real(wp) :: inv_cell(max_dim) = 0.0_wp  !< 1 / cell side per axis
    real(wp) :: period(max_dim) = 0.0_wp    !< period length on periodic axes
    integer :: ncell = 0
    integer, allocatable :: cell_start(:)   !< (ncell + 1) first sorted index of each cell
    integer, allocatable :: cell_of(:)      !< cell of each particle (scratch)
    integer, allocatable :: order(:)        !< sorting permutation (scratch)
    integer, allocatable :: fluid_count(:)  !< fluid particles per cell
    integer, allocatable :: fluid_near(:)   !< 1 if the cell or a neighbour cell holds fluid
    real(wp) :: inv_period(max_dim) = 0.0_wp !< 1 / period on periodic axes, else 0
    real(wp) :: skin = 0.0_wp               !< Verlet skin [m]
    real(wp) :: cut2 = 0.0_wp               !< (2h + skin)^2, the list radius squared
    real(wp) :: seam_width = 0.0_wp         !< particles this close to a periodic seam use the minimum image
    integer :: max_nb = 0                   !< list slots per particle
    logical :: list_valid = .false.         !< false until the first build
    logical :: build_failed = .false.       !< no list build is specialised for this dimension
    integer, allocatable :: nnb(:)          !< (n) list length of each particle
    integer :: sym_axis = 0                 !< axis of the symmetry plane (0: none)
    real(wp) :: sym_coord = 0.0_wp          !< its position (domain_max on that axis)
    integer, allocatable :: nnb_m(:)        !< (n) mirror entries, stored after the nnb(i) normal ones
    !> a fluid particle's normal entries, and its mirror entries, list the fluid neighbours first
    !> and the walls after them (each part in sweep order), so that a pair loop can take a sum
    !> over the fluid neighbours as a partial sum of the sum over all (sph_rates_body.inc)
    logical :: fluid_first = .false.
    integer, allocatable :: nbr(:,:)        !< (max_nb + 1, n) neighbours of each particle (sorted indices); the
                                            !< last row takes the list build's rejected candidates
    real(wp), allocatable :: pos_build(:,:) !< (dim, n) positions at the last build
    !> upstream's x-periodic seam (quirk 23): a pair across the seam counts only between
    !> upstream's first and last cell columns, x0 + [0, 2h) and [x0 + (ncol-1) 2h, ...)
    logical :: seam_upstream = .false.
    real(wp) :: seam_x0 = 0.0_wp          !< upstream grid origin: min particle x - 0.1 h
    real(wp) :: seam_inv_cell = 0.0_wp    !< 1 / (2h)
    integer :: seam_ncol = 0              !< upstream's number of columns (the last absorbs the rest)
  end type grid_t

  interface
    !> The list build, specialised per dimension (generated from sph_list_build_body.inc:
    !> sph_neighbours_specialised.f90); ierr = 1 where none is.
    module subroutine list_build_dispatch(p, g, most, ierr)
      type(particles_t), intent(in) :: p
      type(grid_t), intent(inout) :: g
      integer, intent(out) :: most, ierr
    end subroutine list_build_dispatch
  end interface

contains

  !> Builds the grid for the domain of `opt` and n particles; fails if it would be too large.
  subroutine grid_init(g, opt, n, ierr, errmsg)
    type(grid_t), intent(out) :: g
    type(options_t), intent(in) :: opt
    integer, intent(in) :: n
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    real(wp) :: length, cell_min
    integer :: d
    real(wp) :: ncell_real

    ierr = 0
    errmsg = ''
    g%dim = opt%dim
    ! the skin must leave three cells on each periodic axis (validated length >= 6h)
    g%skin = skin_fraction * 2.0_wp * opt%h
    do d = 1, opt%dim
      if (opt%periodic(d) == 1) g%skin = min(g%skin, 0.999_wp * (opt%domain_max(d) - opt%domain_min(d)) / 3.0_wp &
                                                      - 2.0_wp * opt%h)
    end do
    g%skin = max(0.0_wp, g%skin)
    cell_min = 2.0_wp * opt%h + g%skin
    g%cut2 = cell_min**2
    ! list pairs stay within 2h + 2 skin of each other (built within 2h + skin, each moving less
    ! than skin/2 before the next build): a particle farther than that from a seam has no pair
    ! across it; a quarter more for round-off (a particle inside the band only pays for the image)
    g%seam_width = 1.25_wp * (cell_min + g%skin)
    ncell_real = 1.0_wp
    do d = 1, opt%dim
      length = opt%domain_max(d) - opt%domain_min(d)
      g%origin(d) = opt%domain_min(d)
      g%periodic(d) = opt%periodic(d)
      if (opt%periodic(d) == 1) then
        g%nc(d) = max(1, int(length / cell_min))
        g%period(d) = length
        g%inv_period(d) = 1.0_wp / length
      else
        g%nc(d) = max(1, ceiling(length / cell_min))
      end if
      g%inv_cell(d) = real(g%nc(d), wp) / length
      if (opt%periodic(d) == 0) g%inv_cell(d) = 1.0_wp / cell_min
      ncell_real = ncell_real * real(g%nc(d), wp)
    end do
    if (ncell_real > 2.0e8_wp) then
      ierr = 1
      write (errmsg, '(a,es10.3,a)') 'the domain needs ', ncell_real, &
        ' neighbour cells (allowed at most 2e8): shrink domain_min/domain_max or increase dx'
      return
    end if
    g%ncell = product(g%nc(1:opt%dim))
    allocate(g%cell_start(g%ncell + 1), g%cell_of(n), g%order(n), g%fluid_count(g%ncell), g%fluid_near(g%ncell), &
             stat=ierr)
    if (ierr == 0) then
      g%max_nb = max_nb_initial(opt%dim)
      allocate(g%nnb(n), g%nnb_m(n), g%nbr(g%max_nb + 1, n), g%pos_build(opt%dim, n), stat=ierr)
    end if
    if (ierr /= 0) then
      ierr = 1
      write (errmsg, '(a,i0,a,i0,a)') 'out of memory: the neighbour grid (', g%ncell, ' cells) and list for ', n, &
        ' particles do not fit (use a larger geometry.dx or a smaller domain)'
      return
    end if
    g%nnb_m = 0
    g%sym_axis = opt%symmetry_axis
    if (g%sym_axis > 0) g%sym_coord = opt%domain_max(g%sym_axis)
    g%list_valid = .false.
  end subroutine grid_init

  !> Makes the neighbour list valid for the current positions: re-sorts the particles and
  !> rebuilds the list when some particle moved more than (just under) skin/2 since the last build.
  subroutine grid_update(g, p)
    type(grid_t), intent(inout) :: g
    type(particles_t), intent(inout) :: p
    if (g%list_valid) then
      ! 0.49 rather than 0.5 keeps the bound safe against round-off (and forces a rebuild for skin = 0)
      if (max_displacement2(g, p) < (0.49_wp * g%skin)**2) return
    end if
    call grid_bin(g, p)
    call build_list(g, p)
    g%list_valid = .true.
  end subroutine grid_update

  !> True where x lies so close to a periodic seam that a list pair may need the minimum image.
  pure logical function grid_near_seam(g, x)
    type(grid_t), intent(in) :: g
    real(wp), intent(in) :: x(:)
    integer :: d
    grid_near_seam = .false.
    do d = 1, g%dim
      if (g%periodic(d) == 1) grid_near_seam = grid_near_seam .or. x(d) - g%origin(d) < g%seam_width &
        .or. g%origin(d) + g%period(d) - x(d) < g%seam_width
    end do
  end function grid_near_seam

  !> Upstream's seam sweep: a pair whose minimum image crosses the x seam is evaluated
  !> only when one particle is in upstream's last cell column and the other in its first.
  pure logical function grid_seam_pair_kept(g, xa, xb) result(kept)
    type(grid_t), intent(in) :: g
    real(wp), intent(in) :: xa, xb
    integer :: ca, cb
    ca = min(g%seam_ncol, int((xa - g%seam_x0) * g%seam_inv_cell) + 1)
    cb = min(g%seam_ncol, int((xb - g%seam_x0) * g%seam_inv_cell) + 1)
    kept = (ca == 1 .and. cb == g%seam_ncol) .or. (cb == 1 .and. ca == g%seam_ncol)
  end function grid_seam_pair_kept

  !> Image `image` of particle i at x: 1, i itself over its normal list entries; 2, i reflected
  !> at the symmetry plane over its mirror entries. xi is the image's position, sgn the signs
  !> that bring the image's vectors back into i's frame, k_lo:k_hi the list range of g%nbr(:, i).
  pure subroutine grid_image(g, i, x, image, xi, sgn, k_lo, k_hi)
    type(grid_t), intent(in) :: g
    integer, intent(in) :: i, image
    real(wp), intent(in) :: x(:)
    real(wp), intent(out) :: xi(:), sgn(:)
    integer, intent(out) :: k_lo, k_hi
    integer :: sa
    xi(1:size(x)) = x
    sgn = 1.0_wp
    k_lo = 1
    k_hi = g%nnb(i)
    if (image == 2) then
      sa = max(1, g%sym_axis)
      xi(sa) = 2.0_wp * g%sym_coord - xi(sa)
      sgn(sa) = -1.0_wp
      k_lo = g%nnb(i) + 1
      k_hi = g%nnb(i) + g%nnb_m(i)
    end if
  end subroutine grid_image

  !> Reorders list in place so that the fluid neighbours come first and the walls after them,
  !> each part in its old order (list builds only: not a hot loop).
  pure subroutine list_fluid_first(list, kind)
    integer, intent(inout) :: list(:)
    integer, intent(in) :: kind(:)
    integer :: walls(size(list)), k, nf, nw
    nf = 0
    nw = 0
    do k = 1, size(list)
      if (kind(list(k)) == kind_fluid) then
        nf = nf + 1
        list(nf) = list(k)
      else
        nw = nw + 1
        walls(nw) = list(k)
      end if
    end do
    list(nf + 1:nf + nw) = walls(1:nw)
  end subroutine list_fluid_first

  !> Re-sizes the per-particle arrays for n particles (a process's share changed, sph_parallel);
  !> the list must be rebuilt after.
  subroutine grid_resize(g, n)
    type(grid_t), intent(inout) :: g
    integer, intent(in) :: n
    if (size(g%cell_of) == n) return
    deallocate(g%cell_of, g%order, g%nnb, g%nnb_m, g%nbr, g%pos_build)
    allocate(g%cell_of(n), g%order(n), g%nnb(n), g%nnb_m(n), g%nbr(g%max_nb + 1, n), g%pos_build(g%dim, n))
    g%nnb = 0
    g%nnb_m = 0
    g%list_valid = .false.
  end subroutine grid_resize

  !> The largest squared displacement since the last build of the particles this process
  !> advances (ghost(i) = 0), for the rebuild decision that all ranks share (sph_parallel).
  real(wp) function grid_max_displacement2(g, p) result(dmax2)
    type(grid_t), intent(in) :: g
    type(particles_t), intent(in) :: p
    integer :: i, d
    real(wp) :: dx, d2
    dmax2 = 0.0_wp
    !$omp parallel do default(none) shared(g, p) private(i, d, dx, d2) reduction(max: dmax2)
    do i = 1, p%n
      if (p%ghost(i) /= 0) cycle
      d2 = 0.0_wp
      do d = 1, p%dim
        dx = p%pos(d, i) - g%pos_build(d, i)
        if (g%periodic(d) == 1) dx = dx - g%period(d) * anint(dx * g%inv_period(d))
        d2 = d2 + dx * dx
      end do
      dmax2 = max(dmax2, d2)
    end do
    !$omp end parallel do
  end function grid_max_displacement2

  !> Largest squared displacement (minimum image on periodic axes) since the last build (one
  !> process: no halo copies, every particle counts).
  real(wp) function max_displacement2(g, p) result(dmax2)
    type(grid_t), intent(in) :: g
    type(particles_t), intent(in) :: p
    dmax2 = grid_max_displacement2(g, p)
  end function max_displacement2

  !> Fills nnb/nbr from the cell sweep (grid_bin must have run); grows nbr on overflow.
  subroutine build_list(g, p)
    type(grid_t), intent(inout) :: g
    type(particles_t), intent(inout) :: p
    integer :: most, ierr
    do
      call list_build_dispatch(p, g, most, ierr)
      if (ierr /= 0) then
        ! no list build for this dimension: an empty list, reported by the solver's check
        g%nnb = 0
        g%nnb_m = 0
        g%build_failed = .true.
        return
      end if
      if (most <= g%max_nb) exit
      ! some particle had more neighbours than slots: grow with a margin and sweep again
      deallocate(g%nbr)
      g%max_nb = most + most / 4 + 8
      allocate(g%nbr(g%max_nb + 1, p%n))
    end do
    g%pos_build(:, 1:p%n) = p%pos(:, 1:p%n)
  end subroutine build_list

  !> Integer cell coordinates (0-based, clamped to the grid) of position x.
  pure subroutine grid_cell_coords(g, x, ic)
    type(grid_t), intent(in) :: g
    real(wp), intent(in) :: x(:)
    integer, intent(out) :: ic(max_dim)
    integer :: d
    ic = 0
    do d = 1, g%dim
      ic(d) = min(g%nc(d) - 1, max(0, int((x(d) - g%origin(d)) * g%inv_cell(d))))
    end do
  end subroutine grid_cell_coords

  !> Sorts the particles by cell (stable counting sort) and fills cell_start.
  subroutine grid_bin(g, p)
    type(grid_t), intent(inout) :: g
    type(particles_t), intent(inout) :: p
    integer :: i, c, ic(max_dim), slot
    logical :: sorted

    !$omp parallel do default(none) shared(g, p) private(i, ic)
    do i = 1, p%n
      call grid_cell_coords(g, p%pos(:, i), ic)
      g%cell_of(i) = 1 + ic(1) + g%nc(1) * (ic(2) + g%nc(2) * ic(3))
    end do
    !$omp end parallel do
    g%cell_start = 0
    do i = 1, p%n
      g%cell_start(g%cell_of(i) + 1) = g%cell_start(g%cell_of(i) + 1) + 1
    end do
    g%cell_start(1) = 1
    do c = 2, g%ncell + 1
      g%cell_start(c) = g%cell_start(c) + g%cell_start(c - 1)
    end do
    ! place particles; cell_start(c) is used as the running slot, then restored
    do i = 1, p%n
      c = g%cell_of(i)
      slot = g%cell_start(c)
      g%order(slot) = i
      g%cell_start(c) = slot + 1
    end do
    do c = g%ncell, 2, -1
      g%cell_start(c) = g%cell_start(c - 1)
    end do
    g%cell_start(1) = 1
    ! already in cell order (a decomposed run's rebuild sorts before binning; a restored list):
    ! nothing to move
    sorted = .true.
    do i = 1, p%n
      if (g%order(i) /= i) then
        sorted = .false.
        exit
      end if
    end do
    if (.not. sorted) call particles_permute(p, g%order)
    call mark_fluid_cells(g, p)
  end subroutine grid_bin

  !> fluid_near(c) = 1 where cell c or one of its neighbours holds fluid, so boundary
  !> particles far from the fluid skip their neighbour sweep.
  subroutine mark_fluid_cells(g, p)
    type(grid_t), intent(inout) :: g
    type(particles_t), intent(in) :: p
    integer :: i, c, ix, iy, iz, ox, oy, oz, jx, jy, jz, lo(max_dim), hi(max_dim)

    g%fluid_count = 0
    do i = 1, p%n
      if (p%kind(i) == kind_fluid) g%fluid_count(g%cell_of(g%order(i))) = &
        g%fluid_count(g%cell_of(g%order(i))) + 1
    end do
    lo = 0
    hi = 0
    lo(1:g%dim) = -1
    hi(1:g%dim) = 1
    g%fluid_near = 0
    do iz = 0, g%nc(3) - 1
      do iy = 0, g%nc(2) - 1
        do ix = 0, g%nc(1) - 1
          c = 1 + ix + g%nc(1) * (iy + g%nc(2) * iz)
          if (g%fluid_count(c) == 0) cycle
          do oz = lo(3), hi(3)
            jz = wrap(iz + oz, 3)
            if (jz < 0) cycle
            do oy = lo(2), hi(2)
              jy = wrap(iy + oy, 2)
              if (jy < 0) cycle
              do ox = lo(1), hi(1)
                jx = wrap(ix + ox, 1)
                if (jx < 0) cycle
                g%fluid_near(1 + jx + g%nc(1) * (jy + g%nc(2) * jz)) = 1
              end do
            end do
          end do
        end do
      end do
    end do

  contains

    !> Cell index along axis d with periodic wrap; -1 outside a non-periodic grid.
    integer function wrap(k, d)
      integer, intent(in) :: k, d
      wrap = k
      if (k < 0 .or. k >= g%nc(d)) then
        wrap = -1
        if (g%periodic(d) == 1) wrap = modulo(k, g%nc(d))
      end if
    end function wrap
  end subroutine mark_fluid_cells

  !> Rebuilds the neighbour list of a checkpoint bitwise as it was: the particles must be in
  !> their order of the last build and pos_ref their positions at that build. Binning pos_ref
  !> (a stable sort of already sorted particles) gives the identity order, the same cells and
  !> the same list entries; the current positions are then put back.
  subroutine grid_restore_list(g, p, pos_ref, ierr, errmsg)
    type(grid_t), intent(inout) :: g
    type(particles_t), intent(inout) :: p
    real(wp), intent(in) :: pos_ref(:,:)
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    real(wp), allocatable :: pos_now(:,:)
    integer :: i

    ierr = 0
    errmsg = ''
    if (size(pos_ref, 1) /= p%dim .or. size(pos_ref, 2) /= p%n) then
      ierr = 1
      write (errmsg, '(a,i0,a,i0,a,i0,a,i0,a)') 'neighbour reference positions have shape (', size(pos_ref, 1), &
        ', ', size(pos_ref, 2), '), need (', p%dim, ', ', p%n, ')'
      return
    end if
    pos_now = p%pos(:, 1:p%n)
    p%pos(:, 1:p%n) = pos_ref
    call grid_bin(g, p)
    do i = 1, p%n
      if (g%order(i) /= i) then
        ierr = 1
        errmsg = 'checkpoint is inconsistent: its particles are not in the cell order of its neighbour list'
        return
      end if
    end do
    call build_list(g, p)
    g%list_valid = .true.
    p%pos(:, 1:p%n) = pos_now
  end subroutine grid_restore_list

  ! The point form of the pair walk (sph_pair_walk.inc is the particle form): the particles near a
  ! point x (a probe) are those of the 3^dim cells around it and, within 2h of a symmetry plane,
  ! around its mirror image, at the minimum-image distance. Used by the probes (sph_probes).

  !> 2 where x lies within 2h of the symmetry plane (its mirror image counts too), else 1.
  pure integer function grid_point_images(g, x, h) result(n_images)
    type(grid_t), intent(in) :: g
    real(wp), intent(in) :: x(max_dim), h
    n_images = 1
    if (g%sym_axis > 0) then
      if (g%sym_coord - x(g%sym_axis) < 2.0_wp * h) n_images = 2
    end if
  end function grid_point_images

  !> The point itself (image 1) or its reflection in the symmetry plane (image 2, sgn = -1).
  pure subroutine grid_point_image(g, x, image, xi, sgn)
    type(grid_t), intent(in) :: g
    real(wp), intent(in) :: x(max_dim)
    integer, intent(in) :: image
    real(wp), intent(out) :: xi(max_dim), sgn
    xi = x
    sgn = 1.0_wp
    if (image == 2) then
      xi(g%sym_axis) = 2.0_wp * g%sym_coord - x(g%sym_axis)
      sgn = -1.0_wp
    end if
  end subroutine grid_point_image

  !> The (1-based) cells around point x: 3^dim of them, wrapped on periodic axes, clipped
  !> at the edges of non-periodic ones.
  pure subroutine grid_point_cells(g, x, cells, ncells)
    type(grid_t), intent(in) :: g
    real(wp), intent(in) :: x(max_dim)
    integer, intent(out) :: cells(27), ncells
    integer :: ic(max_dim), jc(max_dim), o1, o2, o3, lo(max_dim), hi(max_dim), d
    logical :: ok
    call grid_cell_coords(g, x, ic)
    lo = 0
    hi = 0
    lo(1:g%dim) = -1
    hi(1:g%dim) = 1
    ncells = 0
    do o3 = lo(3), hi(3)
      do o2 = lo(2), hi(2)
        do o1 = lo(1), hi(1)
          jc = ic + [o1, o2, o3]
          ok = .true.
          do d = 1, g%dim
            if (jc(d) < 0 .or. jc(d) >= g%nc(d)) then
              if (g%periodic(d) == 1) then
                jc(d) = modulo(jc(d), g%nc(d))
              else
                ok = .false.
              end if
            end if
          end do
          if (.not. ok) cycle
          ncells = ncells + 1
          cells(ncells) = 1 + jc(1) + g%nc(1) * (jc(2) + g%nc(2) * jc(3))
        end do
      end do
    end do
  end subroutine grid_point_cells

  !> |x - y|^2 with the minimum image on periodic axes (inv_period = 0 elsewhere).
  pure real(wp) function grid_point_r2(g, x, y, dim) result(r2)
    type(grid_t), intent(in) :: g
    real(wp), intent(in) :: x(max_dim), y(:)
    integer, intent(in) :: dim
    integer :: d
    real(wp) :: dd
    r2 = 0.0_wp
    do d = 1, dim
      dd = x(d) - y(d)
      dd = dd - g%period(d) * anint(dd * g%inv_period(d))
      r2 = r2 + dd * dd
    end do
  end function grid_point_r2

end module sph_neighbours
