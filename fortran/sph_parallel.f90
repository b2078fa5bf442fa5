!> Domain decomposition of one run over MPI ranks: slabs of whole cell columns along x.
!>
!> Each rank owns the particles (fluid and walls) whose neighbour cell lies in its columns and
!> holds, after them in cell order, halo copies (p%ghost = 1) of every particle in the one
!> column on either side (the cell side is at least 2h + skin, so one column holds every
!> listed neighbour), across the periodic seam too. The grid stays the global grid: cell
!> indices, the sweep order, the seam's minimum image are those of a one-process run.
!>
!> Same answer as one process, bitwise: a particle's pair sums run over its list in sweep order
!> (cells in offset order, a cell's particles in sorted order), so they match where every cell
!> holds the same particles in the same order. One process sorts by cell, stably, at each
!> rebuild: within a cell, particles keep their order of the last rebuild, that is (previous
!> cell, previous place in it). Here each rank sorts what it owns by (new cell, previous cell),
!> stably: a previous cell belonged to one rank, which sends its particles in their order, so
!> the ties keep the one-process order. Halo copies arrive from their owner in its order.
!> Everything global is an exact reduction: maxima (time step, rebuild decision, checks) and
!> fixed-point sums (sph_exact_sum).
!>
!> Between rebuilds the halo set is fixed and refreshed from the owners before each use
!> (parallel_refresh): at the start of a force evaluation, after the wall velocities, before a
!> density filter. Migration happens at rebuilds only; particles never leave between them.
module sph_parallel
  use sph_kinds, only: wp, max_dim, errmsg_len
  use sph_transport, only: transport_t, transport_open, transport_max, transport_alltoallv, transport_built_with_mpi, &
                           transport_sum_disjoint
  use sph_particles, only: particles_t, particles_alloc, particles_pack, particles_unpack, particles_record_size, &
                           kind_fluid, neighbour_record_size, neighbour_pack, neighbour_unpack
  use sph_neighbours, only: grid_t, grid_update, grid_cell_coords, grid_resize, grid_max_displacement2, &
                            grid_restore_list
  use sph_timers, only: wall_seconds
  use, intrinsic :: iso_fortran_env, only: int64
  implicit none
  private
  public :: parallel_t, parallel_start, parallel_grid_update, parallel_refresh, parallel_owned_count, parallel_owner_of
  public :: refresh_all, refresh_vel_visc, refresh_neighbours

  !> what a refresh sends: the whole record (before probe samples), what a neighbour's pair terms
  !> read (neighbour_pack: the force evaluations and filters), the wall velocities
  integer, parameter :: refresh_all = 0, refresh_vel_visc = 1, refresh_neighbours = 2
  !> relative cost of a wall particle against a fluid one in the first column balance (walls list
  !> fluid only); later balances count list entries, plus particle_cost per particle
  real(wp), parameter :: wall_weight = 0.25_wp, particle_cost = 8.0_wp
  !> the deepest halo (cells on either side) a decomposition uses
  integer, parameter :: max_halo = 2

  type parallel_t
    logical :: active = .false.
    type(transport_t) :: t
    !> the ranks as a grid px x py (x fastest: rank = rx + px ry); y is split in 3D only, x first
    integer :: px = 1, py = 1
    integer, allocatable :: col_owner(:)   !< (0:nc(1)-1) the x coordinate rx of the ranks owning each cell column
    integer, allocatable :: col_lo(:), col_hi(:)  !< (px) first and last column of each rx
    integer, allocatable :: row_owner(:)   !< (0:nc(2)-1) the y coordinate ry owning each lateral cell row (3D)
    integer, allocatable :: row_lo(:), row_hi(:)  !< (py) first and last row of each ry
    integer, allocatable :: cell(:)        !< (n) cell of each local particle at the last rebuild (0 before)
    !> halo refresh: to rank q - 1 go send_idx(send_ptr(q) + 1 : send_ptr(q + 1)); from it arrive the
    !> copies at recv_idx(recv_ptr(q) + 1 : recv_ptr(q + 1)), in that order
    integer, allocatable :: send_idx(:), send_ptr(:), recv_idx(:), recv_ptr(:)
    real(wp), allocatable :: sbuf(:, :), rbuf(:, :)   !< message buffers of whole records
    real(wp), allocatable :: vbuf_s(:, :), vbuf_r(:, :) !< and of the wall velocities
    real(wp), allocatable :: nbuf_s(:, :), nbuf_r(:, :) !< and of the neighbour records (neighbour_pack)
    integer :: rebuilds = 0
    integer :: depth = 1                 !< halo columns on either side
    !> rebalance where the slabs' costs differ by more than this fraction (0: never)
    real(wp) :: rebalance_tolerance = 0.03_wp
    real(wp) :: imbalance = 0.0_wp       !< of the slabs' costs at the last rebuild (max / mean - 1)
    real(wp) :: busy_last = 0.0_wp       !< the busy seconds at the last rebuild
    integer :: rebalances = 0            !< column ranges changed so far
    logical :: pending = .false.         !< new ranges planned for the next rebuild
    logical :: columns_changed = .false. !< the last rebuild applied new ranges (probes follow)
    integer, allocatable :: next_owner(:), next_lo(:), next_hi(:)
    real(wp) :: rebuild_seconds = 0.0_wp  !< wall time of the rebuilds (messages, packing, sorting; not the list)
  end type parallel_t

contains

  !> Starts the decomposition on the communicator with Fortran handle `handle`, after
  !> solver_setup. Every rank must hold the same full particle set; each keeps its own share.
  !> halo_depth: columns of halo on either side (1: the pair loops; 2: wave probes, whose column
  !> search reads the neighbours of particles up to h from the probe).
  !> slabs_x: the ranks along x (0: chosen, slabs along x first; else it must divide the ranks).
  subroutine parallel_start(par, handle, g, p, halo_depth, slabs_x, ierr, errmsg)
    type(parallel_t), intent(inout) :: par
    integer, intent(in) :: handle, halo_depth, slabs_x
    type(grid_t), intent(inout) :: g
    type(particles_t), intent(inout) :: p
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    integer :: ncol, nr, i, r, ic(max_dim), n_keep
    real(wp) :: weight(0:g%nc(1) - 1), row_weight(0:g%nc(2) - 1)
    integer, allocatable :: keep(:)
    real(wp), allocatable :: ref(:, :)
    logical :: adopt

    errmsg = ''
    if (.not. transport_built_with_mpi) then
      ierr = 1
      errmsg = 'this build has no MPI: reinstall with OpenMPI present (tools/setup.sh installs it) to run on ranks'
      return
    end if
    call transport_open(par%t, handle, ierr)
    if (ierr /= 0) then
      errmsg = 'MPI is not initialised (start the run under mpirun, with mpi4py imported)'
      return
    end if
    ncol = g%nc(1)
    nr = par%t%nranks
    par%depth = halo_depth
    call choose_grid(par, g, nr, slabs_x, ierr)
    if (ierr /= 0) then
      write (errmsg, '(a,i0,a,i0,a,i0,a,i0,a)') 'too many ranks: the domain has ', ncol, ' x ', g%nc(2), &
        ' neighbour cells across x and y for ', nr, ' ranks (each rank needs one cell along each split axis, and on '// &
        'a periodic axis ', 2 * par%depth, ' more outside its own; y splits in 3D only): use fewer ranks'
      return
    end if
    ! a valid list (a run restored from its checkpoint): the decomposition adopts it as it stands,
    ! by the cells of its build, with no rebuild now (a one-process run makes none either)
    adopt = g%list_valid
    ref = p%pos(:, 1:p%n)
    if (adopt) ref = g%pos_build(:, 1:p%n)
    ! balance the columns, and the lateral rows, by particle count (all ranks hold the same
    ! particles, so they agree)
    weight = 0.0_wp
    row_weight = 0.0_wp
    do i = 1, p%n
      call grid_cell_coords(g, ref(:, i), ic)
      weight(ic(1)) = weight(ic(1)) + merge(1.0_wp, wall_weight, p%kind(i) == kind_fluid)
      row_weight(ic(2)) = row_weight(ic(2)) + merge(1.0_wp, wall_weight, p%kind(i) == kind_fluid)
    end do
    allocate(par%col_owner(0:ncol - 1), par%col_lo(par%px), par%col_hi(par%px))
    allocate(par%next_owner(0:ncol - 1), par%next_lo(par%px), par%next_hi(par%px))
    allocate(par%row_owner(0:g%nc(2) - 1), par%row_lo(par%py), par%row_hi(par%py))
    call assign_columns(weight, par%px, par%col_owner, par%col_lo, par%col_hi)
    call assign_columns(row_weight, par%py, par%row_owner, par%row_lo, par%row_hi)
    do r = 1, par%px
      if (g%periodic(1) == 1 .and. par%px > 1 .and. par%col_hi(r) - par%col_lo(r) + 1 > ncol - 2 * par%depth) then
        ierr = 1
        write (errmsg, '(a,i0,a,i0,a)') 'the particles are too unevenly spread along x for ', par%px, &
          ' slabs (one takes all but ', ncol - (par%col_hi(r) - par%col_lo(r) + 1), ' columns): use fewer ranks'
        return
      end if
    end do
    do r = 1, par%py
      if (g%periodic(2) == 1 .and. par%py > 1 .and. par%row_hi(r) - par%row_lo(r) + 1 > g%nc(2) - 2 * par%depth) then
        ierr = 1
        write (errmsg, '(a,i0,a)') 'the particles are too unevenly spread along y for ', par%py, &
          ' lateral slabs: use fewer ranks'
        return
      end if
    end do
    par%active = .true.
    if (adopt) then
      call adopt_list(par, g, p, ref, ierr, errmsg)
      return
    end if
    ! keep this rank's particles, in their order
    allocate(keep(p%n))
    n_keep = 0
    do i = 1, p%n
      if (rank_of_cell(par, g, cell_index(g, p%pos(:, i))) == par%t%rank) then
        n_keep = n_keep + 1
        keep(n_keep) = i
      end if
    end do
    call select_particles(p, keep(1:n_keep))
    allocate(par%cell(p%n))
    par%cell = 0
    p%ghost = 0
    call grid_resize(g, p%n)
    g%list_valid = .false.
    ierr = 0
  end subroutine parallel_start

  !> The decomposition of a one-process state whose list is valid (every rank holds all of it, in
  !> the cell order of its last build at positions ref): each rank keeps, in that order, the
  !> particles of its columns and, as halo copies, those of the columns around; the refresh lists
  !> follow from the same order on both sides; the list is rebuilt from ref as it was
  !> (grid_restore_list). Nothing moves between ranks until the next rebuild, as in one process.
  subroutine adopt_list(par, g, p, ref, ierr, errmsg)
    type(parallel_t), intent(inout) :: par
    type(grid_t), intent(inout) :: g
    type(particles_t), intent(inout) :: p
    real(wp), intent(in) :: ref(:, :)
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    integer :: i, k, q, nr, me, c, owner, n_keep, m, n_ghost
    integer, allocatable :: keep(:), cell(:), owner_of(:), sends(:, :)
    logical, allocatable :: ghost(:)
    real(wp), allocatable :: ref_kept(:, :)
    nr = par%t%nranks
    me = par%t%rank
    allocate(keep(p%n), cell(p%n), owner_of(p%n), ghost(p%n))
    n_keep = 0
    do i = 1, p%n
      c = cell_index(g, ref(:, i))
      owner = rank_of_cell(par, g, c)
      if (owner /= me .and. .not. in_halo(par, g, c, me)) cycle
      n_keep = n_keep + 1
      keep(n_keep) = i
      cell(n_keep) = c
      owner_of(n_keep) = owner
      ghost(n_keep) = owner /= me
    end do
    ref_kept = ref(:, keep(1:n_keep))
    call select_particles(p, keep(1:n_keep))
    allocate(par%cell(p%n))
    par%cell = cell(1:n_keep)
    p%ghost = merge(1, 0, ghost(1:n_keep))
    ! refresh lists: to q my particles in q's halo, from q its particles here, both in this order
    allocate(sends(p%n, 2))
    if (allocated(par%send_idx)) deallocate(par%send_idx, par%send_ptr, par%recv_idx, par%recv_ptr)
    allocate(par%send_ptr(nr + 1), par%recv_ptr(nr + 1))
    par%send_ptr(1) = 0
    par%recv_ptr(1) = 0
    m = 0
    n_ghost = 0
    do q = 1, nr
      do k = 1, p%n
        if (p%ghost(k) == 0 .and. q - 1 /= me .and. in_halo(par, g, par%cell(k), q - 1)) then
          m = m + 1
          sends(m, 1) = k
        end if
      end do
      par%send_ptr(q + 1) = m
    end do
    allocate(par%send_idx(max(1, m)))
    par%send_idx(1:m) = sends(1:m, 1)
    do q = 1, nr
      do k = 1, p%n
        if (p%ghost(k) == 1 .and. owner_of(k) == q - 1) then
          n_ghost = n_ghost + 1
          sends(n_ghost, 2) = k
        end if
      end do
      par%recv_ptr(q + 1) = n_ghost
    end do
    allocate(par%recv_idx(max(1, n_ghost)))
    par%recv_idx(1:n_ghost) = sends(1:n_ghost, 2)
    call grid_resize(g, p%n)
    call grid_restore_list(g, p, ref_kept, ierr, errmsg)
  end subroutine adopt_list

  !> True where cell c lies in the halo of rank r: not its own, and along each split axis within
  !> depth cells of its range (wrapped on a periodic axis).
  logical function in_halo(par, g, c, r) result(yes)
    type(parallel_t), intent(in) :: par
    type(grid_t), intent(in) :: g
    integer, intent(in) :: c, r
    integer :: ix, iy
    yes = .false.
    if (rank_of_cell(par, g, c) == r) return
    ix = modulo(c - 1, g%nc(1))
    iy = modulo((c - 1) / g%nc(1), g%nc(2))
    yes = near_range(ix, par%col_lo(modulo(r, par%px) + 1), par%col_hi(modulo(r, par%px) + 1), par%px, 1) .and. &
          near_range(iy, par%row_lo(r / par%px + 1), par%row_hi(r / par%px + 1), par%py, 2)
  contains
    !> index k within depth of [lo, hi] along axis a (every index where the axis is not split)
    logical function near_range(k, lo, hi, parts, a) result(near)
      integer, intent(in) :: k, lo, hi, parts, a
      integer :: d
      near = parts == 1 .or. (k >= lo .and. k <= hi)
      do d = 1, par%depth
        near = near .or. k == neighbour_index(g, lo - d, a) .or. k == neighbour_index(g, hi + d, a)
      end do
    end function near_range
  end function in_halo

  !> The ranks other than me whose halo holds cell c, in rank order: the owners of the cells
  !> within depth of c along each split axis are the candidates, in_halo decides.
  subroutine halo_targets(par, g, c, me, targets, n)
    type(parallel_t), intent(in) :: par
    type(grid_t), intent(in) :: g
    integer, intent(in) :: c, me
    integer, intent(out) :: targets(:), n
    integer :: ix, iy, rx(2 * max_halo + 1), ry(2 * max_halo + 1), nx, ny, a, b, q, k
    ix = modulo(c - 1, g%nc(1))
    iy = modulo((c - 1) / g%nc(1), g%nc(2))
    call owners_near(ix, 1, par%col_owner, rx, nx)
    call owners_near(iy, 2, par%row_owner, ry, ny)
    n = 0
    do b = 1, ny
      do a = 1, nx
        q = rx(a) + par%px * ry(b)
        if (q == me) cycle
        if (.not. in_halo(par, g, c, q)) cycle
        n = n + 1
        targets(n) = q
      end do
    end do
    ! rank order (the refresh lists are built per rank in that order)
    do a = 2, n
      q = targets(a)
      k = a - 1
      do while (k >= 1)
        if (targets(k) <= q) exit
        targets(k + 1) = targets(k)
        k = k - 1
      end do
      targets(k + 1) = q
    end do
  contains
    !> The distinct owners (rank coordinates along axis ax) of the cells within depth of index i.
    subroutine owners_near(i, ax, owner, found, nf)
      integer, intent(in) :: i, ax, owner(0:)
      integer, intent(out) :: found(:), nf
      integer :: d, j
      nf = 0
      do d = -par%depth, par%depth
        j = neighbour_index(g, i + d, ax)
        if (j < 0) cycle
        if (any(found(1:nf) == owner(j))) cycle
        nf = nf + 1
        found(nf) = owner(j)
      end do
    end subroutine owners_near
  end subroutine halo_targets

  !> The rank owning cell c (1-based global index).
  pure integer function rank_of_cell(par, g, c) result(r)
    type(parallel_t), intent(in) :: par
    type(grid_t), intent(in) :: g
    integer, intent(in) :: c
    r = par%col_owner(modulo(c - 1, g%nc(1))) + par%px * par%row_owner(modulo((c - 1) / g%nc(1), g%nc(2)))
  end function rank_of_cell

  !> The rank whose block holds position x (a probe).
  integer function parallel_owner_of(par, g, x) result(r)
    type(parallel_t), intent(in) :: par
    type(grid_t), intent(in) :: g
    real(wp), intent(in) :: x(:)
    r = rank_of_cell(par, g, cell_index(g, x))
  end function parallel_owner_of

  !> The ranks as px x py: slabs along x while each keeps enough columns (one, and on a periodic
  !> axis 2 depth more outside its own), then y (3D: the lateral axis) for the rest. ierr = 1
  !> where no such grid exists.
  subroutine choose_grid(par, g, nr, slabs_x, ierr)
    type(parallel_t), intent(inout) :: par
    type(grid_t), intent(in) :: g
    integer, intent(in) :: nr, slabs_x
    integer, intent(out) :: ierr
    integer :: px
    ierr = 1
    do px = nr, 1, -1
      if (mod(nr, px) /= 0) cycle
      if (slabs_x > 0 .and. px /= slabs_x) cycle
      if (.not. (fits_axis(px, 1) .and. fits_axis(nr / px, 2))) cycle
      if (nr / px > 1 .and. g%dim /= 3) cycle   ! (2D: the second axis is the vertical)
      par%px = px
      par%py = nr / px
      ierr = 0
      return
    end do
  contains
    logical function fits_axis(parts, a) result(ok)
      integer, intent(in) :: parts, a
      ok = parts <= g%nc(a)
      if (g%periodic(a) == 1 .and. parts > 1) ok = ok .and. g%nc(a) - (g%nc(a) / parts + 1) >= 2 * par%depth
    end function fits_axis
  end subroutine choose_grid

  !> Contiguous column ranges for nr ranks with about equal sums of weight (each rank at least
  !> one column): rank r's slab closes before the column that would take its running sum past
  !> r/nr of the total by more than half that column's weight.
  pure subroutine assign_columns(weight, nr, owner, lo, hi)
    real(wp), intent(in) :: weight(0:)
    integer, intent(in) :: nr
    integer, intent(out) :: owner(0:), lo(:), hi(:)
    integer :: ncol, c, r
    real(wp) :: total, acc
    ncol = size(weight)
    total = sum(weight)
    r = 1
    acc = 0.0_wp
    lo(1) = 0
    do c = 0, ncol - 1
      if (r < nr .and. c > lo(r)) then
        if (acc + 0.5_wp * weight(c) >= total * real(r, wp) / real(nr, wp) .or. ncol - c == nr - r) then
          hi(r) = c - 1
          r = r + 1
          lo(r) = c
        end if
      end if
      owner(c) = r - 1
      acc = acc + weight(c)
    end do
    hi(nr) = ncol - 1
  end subroutine assign_columns

  !> After a rebuild: the cost of each column, over all ranks: the pair-loop seconds its rank spent
  !> since the last rebuild (busy, measured), shared among the rank's columns by their list
  !> entries (plus particle_cost per particle). Where the slabs' costs differ by more than
  !> rebalance_tolerance, the ranges that minimise the largest slab cost (balance_columns) apply at
  !> the next rebuild, whose migration moves the particles. Timings differ from run to run, and so
  !> may the slabs; the answer does not: the one-process order does not depend on who owns what.
  subroutine plan_rebalance(par, g, p, busy)
    type(parallel_t), intent(inout) :: par
    type(grid_t), intent(in) :: g
    type(particles_t), intent(in) :: p
    real(wp), intent(in) :: busy
    real(wp) :: cost(0:g%nc(1) - 1), slab(par%px), new_slab(par%px), entries, spent
    integer :: i, c, r, nr, owner(0:g%nc(1) - 1), lo(par%px), hi(par%px)
    ! the x ranges are balanced (the lateral ones keep their first balance by count)
    nr = par%px
    spent = busy - par%busy_last
    par%busy_last = busy
    if (nr == 1 .or. par%rebalance_tolerance <= 0.0_wp) return
    cost = 0.0_wp
    do i = 1, p%n
      if (p%ghost(i) /= 0) cycle
      c = modulo(par%cell(i) - 1, g%nc(1))
      cost(c) = cost(c) + real(g%nnb(i) + g%nnb_m(i), wp) + particle_cost
    end do
    entries = sum(cost)
    ! this rank's measured seconds, shared by list entries (before any timing: the entries)
    if (spent > 0.0_wp .and. entries > 0.0_wp) cost = cost * (spent / entries)
    call transport_sum_disjoint(par%t, cost)   ! (each column from its owner only)
    do r = 1, nr
      slab(r) = sum(cost(par%col_lo(r):par%col_hi(r)))
    end do
    if (sum(slab) <= 0.0_wp) return
    par%imbalance = maxval(slab) / (sum(slab) / real(nr, wp)) - 1.0_wp
    if (par%imbalance <= par%rebalance_tolerance) return
    call balance_columns(cost, nr, owner, lo, hi)
    do r = 1, nr
      new_slab(r) = sum(cost(lo(r):hi(r)))
      if (g%periodic(1) == 1 .and. hi(r) - lo(r) + 1 > g%nc(1) - 2 * par%depth) return
    end do
    ! worth a migration only where it takes the largest slab down by a tenth of the excess
    if (maxval(new_slab) > maxval(slab) - 0.1_wp * (maxval(slab) - sum(slab) / real(nr, wp))) return
    par%pending = .true.
    par%next_owner = owner
    par%next_lo = lo
    par%next_hi = hi
  end subroutine plan_rebalance

  !> The contiguous ranges of columns, one or more per rank, with the smallest largest sum of
  !> cost (bisection on that largest sum, each bound tested by a greedy fill).
  subroutine balance_columns(cost, nr, owner, lo, hi)
    real(wp), intent(in) :: cost(0:)
    integer, intent(in) :: nr
    integer, intent(out) :: owner(0:), lo(:), hi(:)
    real(wp) :: low, high, mid
    integer :: it
    low = maxval(cost)
    high = sum(cost)
    do it = 1, 60
      mid = 0.5_wp * (low + high)
      if (fits(mid)) then
        high = mid
      else
        low = mid
      end if
    end do
    call fill(high)
  contains
    !> Ranks that a greedy fill up to bound needs (each closing early enough to leave a column per rank).
    pure logical function fits(bound)
      real(wp), intent(in) :: bound
      integer :: c, r
      real(wp) :: acc
      r = 1
      acc = 0.0_wp
      do c = 0, size(cost) - 1
        if (acc + cost(c) > bound .and. acc > 0.0_wp) then
          r = r + 1
          acc = 0.0_wp
        end if
        acc = acc + cost(c)
      end do
      fits = r <= nr
    end function fits

    subroutine fill(bound)
      real(wp), intent(in) :: bound
      integer :: c, r, ncol
      real(wp) :: acc
      ncol = size(cost)
      r = 1
      acc = 0.0_wp
      lo(1) = 0
      do c = 0, ncol - 1
        if (r < nr .and. c > lo(r)) then
          if ((acc + cost(c) > bound .and. acc > 0.0_wp) .or. ncol - c == nr - r) then
            hi(r) = c - 1
            r = r + 1
            lo(r) = c
            acc = 0.0_wp
          end if
        end if
        owner(c) = r - 1
        acc = acc + cost(c)
      end do
      hi(r) = ncol - 1
      ! fewer ranks than nr filled (a very uneven cost): split the last ranges one column at a time
      do while (r < nr)
        r = r + 1
        lo(r) = hi(r - 1)
        hi(r) = hi(r - 1)
        hi(r - 1) = hi(r - 1) - 1
        owner(lo(r)) = r - 1
      end do
    end subroutine fill
  end subroutine balance_columns

  !> Number of particles this rank advances.
  integer function parallel_owned_count(p) result(n)
    type(particles_t), intent(in) :: p
    n = p%n - sum(p%ghost(1:p%n))
  end function parallel_owned_count

  !> grid_update for a decomposed run: the rebuild decision over all ranks (the largest
  !> displacement of any particle), then either a rebuild with migration and a new halo, or a
  !> refresh of the halo copies.
  !> busy: this rank's wall seconds in the pair loops so far (the balance's measure of cost).
  subroutine parallel_grid_update(par, g, p, busy)
    type(parallel_t), intent(inout) :: par
    type(grid_t), intent(inout) :: g
    type(particles_t), intent(inout) :: p
    real(wp), intent(in) :: busy
    real(wp) :: d2(1)
    if (g%list_valid) then
      d2(1) = grid_max_displacement2(g, p)
      call transport_max(par%t, d2)
      ! the one-process test (sph_neighbours grid_update), on the global maximum
      if (d2(1) < (0.49_wp * g%skin)**2) then
        call parallel_refresh(par, p, refresh_neighbours)
        return
      end if
    end if
    call rebuild(par, g, p, busy)
  end subroutine parallel_grid_update

  !> Copies the owners' current values into the halo copies (what = refresh_all: the whole
  !> record; refresh_neighbours: what a neighbour is read for; refresh_vel_visc: the wall
  !> velocities only).
  subroutine parallel_refresh(par, p, what)
    type(parallel_t), intent(inout) :: par
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: what
    integer :: nr, q, k, m, rec, rcount(par%t%nranks), scount(par%t%nranks)
    nr = par%t%nranks
    if (nr == 1) return
    select case (what)
    case (refresh_all)
      rec = particles_record_size(p%dim)
    case (refresh_neighbours)
      rec = neighbour_record_size(p%dim)
    case (refresh_vel_visc)
      rec = p%dim
    case default
      error stop 'parallel_refresh: unknown refresh kind'
    end select
    m = par%send_ptr(nr + 1)
    do q = 1, nr
      scount(q) = par%send_ptr(q + 1) - par%send_ptr(q)
    end do
    if (what == refresh_vel_visc) then
      call ensure(par%vbuf_s, rec, m)
      do k = 1, m
        par%vbuf_s(:, k) = p%vel_visc(:, par%send_idx(k))
      end do
      call transport_alltoallv(par%t, rec, par%vbuf_s, scount, par%vbuf_r, rcount)
      do k = 1, par%recv_ptr(nr + 1)
        p%vel_visc(:, par%recv_idx(k)) = par%vbuf_r(:, k)
      end do
    else if (what == refresh_neighbours) then
      call ensure(par%nbuf_s, rec, m)
      do k = 1, m
        call neighbour_pack(p, par%send_idx(k), par%nbuf_s(:, k))
      end do
      call transport_alltoallv(par%t, rec, par%nbuf_s, scount, par%nbuf_r, rcount)
      do k = 1, par%recv_ptr(nr + 1)
        call neighbour_unpack(p, par%recv_idx(k), par%nbuf_r(:, k))
      end do
    else
      call ensure(par%sbuf, rec, m)
      do k = 1, m
        call particles_pack(p, par%send_idx(k), par%sbuf(:, k))
      end do
      call transport_alltoallv(par%t, rec, par%sbuf, scount, par%rbuf, rcount)
      do k = 1, par%recv_ptr(nr + 1)
        call particles_unpack(p, par%recv_idx(k), par%rbuf(:, k))
      end do
    end if
  end subroutine parallel_refresh

  !> Migration, the one-process order, a new halo, then the list (grid_update on sorted particles).
  subroutine rebuild(par, g, p, busy)
    type(parallel_t), intent(inout) :: par
    type(grid_t), intent(inout) :: g
    type(particles_t), intent(inout) :: p
    real(wp), intent(in) :: busy
    integer :: nr, me, rec, i, k, q, m, n_own, n_ghost, n_loc, col, ic(max_dim), pos_k
    integer :: scount(par%t%nranks), rcount(par%t%nranks), fill(par%t%nranks + 1)
    integer, allocatable :: dest(:), perm(:), final(:), send_of(:), new_cell(:)
    integer :: targets(64), n_targets, c2
    integer, allocatable :: pair_k(:), pair_q(:)
    integer(int64), allocatable :: key(:)
    real(wp), allocatable :: own(:, :), ghosts(:, :), all_rec(:, :)
    real(wp) :: t0

    nr = par%t%nranks
    me = par%t%rank
    rec = particles_record_size(p%dim)
    par%rebuilds = par%rebuilds + 1
    t0 = wall_seconds()
    par%columns_changed = par%pending
    if (par%pending) then
      par%col_owner = par%next_owner
      par%col_lo = par%next_lo
      par%col_hi = par%next_hi
      par%pending = .false.
      par%rebalances = par%rebalances + 1
    end if

    ! 1. every owned particle to the owner of its new cell, with its previous cell
    allocate(dest(p%n))
    scount = 0
    do i = 1, p%n
      dest(i) = -1
      if (p%ghost(i) /= 0) cycle
      dest(i) = rank_of_cell(par, g, cell_index(g, p%pos(:, i)))
      scount(dest(i) + 1) = scount(dest(i) + 1) + 1
    end do
    fill(1) = 0
    do q = 1, nr
      fill(q + 1) = fill(q) + scount(q)
    end do
    call ensure(par%sbuf, rec + 1, fill(nr + 1))
    do i = 1, p%n
      if (dest(i) < 0) cycle
      fill(dest(i) + 1) = fill(dest(i) + 1) + 1
      k = fill(dest(i) + 1)
      call particles_pack(p, i, par%sbuf(1:rec, k))
      par%sbuf(rec + 1, k) = real(par%cell(i), wp)
    end do
    call transport_alltoallv(par%t, rec + 1, par%sbuf, scount, par%rbuf, rcount)
    n_own = sum(rcount)

    ! 2. what this rank owns now, in the one-process order: stably by (new cell, previous cell)
    allocate(key(n_own), new_cell(n_own))
    do k = 1, n_own
      new_cell(k) = cell_index(g, par%rbuf(1:p%dim, k))
      key(k) = int(new_cell(k), int64) * int(g%ncell + 1, int64) + int(nint(par%rbuf(rec + 1, k)), int64)
    end do
    call stable_sort(key, perm)
    own = par%rbuf(1:rec, perm)
    new_cell = new_cell(perm)

    ! 3. the halo: each owned particle to every other rank whose block borders its cell; the
    ! candidates are the owners of the cells within depth of it (a few ranks, not all), tested
    ! exactly; to each rank in the owned order (its copies arrive in that order)
    m = 0
    allocate(pair_k(max(1, n_own)), pair_q(max(1, n_own)))
    do k = 1, n_own
      call halo_targets(par, g, new_cell(k), me, targets, n_targets)
      do c2 = 1, n_targets
        m = m + 1
        if (m > size(pair_k)) then
          pair_k = [pair_k, pair_k]
          pair_q = [pair_q, pair_q]
        end if
        pair_k(m) = k
        pair_q(m) = targets(c2)
      end do
    end do
    scount = 0
    do c2 = 1, m
      scount(pair_q(c2) + 1) = scount(pair_q(c2) + 1) + 1
    end do
    fill(1) = 0
    do q = 1, nr
      fill(q + 1) = fill(q) + scount(q)
    end do
    allocate(send_of(max(1, m)))
    do c2 = 1, m
      fill(pair_q(c2) + 1) = fill(pair_q(c2) + 1) + 1
      send_of(fill(pair_q(c2) + 1)) = pair_k(c2)
    end do
    call ensure(par%sbuf, rec, m)
    do k = 1, m
      par%sbuf(:, k) = own(:, send_of(k))
    end do
    call transport_alltoallv(par%t, rec, par%sbuf, scount, par%rbuf, rcount)
    n_ghost = sum(rcount)
    ghosts = par%rbuf(1:rec, 1:n_ghost)

    ! 4. owned and halo together, stably by cell: each cell comes whole from one rank, in its order
    n_loc = n_own + n_ghost
    deallocate(key)
    allocate(key(n_loc))
    do k = 1, n_own
      key(k) = int(new_cell(k), int64)
    end do
    do k = 1, n_ghost
      key(n_own + k) = int(cell_index(g, ghosts(1:p%dim, k)), int64)
    end do
    call stable_sort(key, final)
    allocate(all_rec(rec, n_loc))
    if (n_own > 0) all_rec(:, 1:n_own) = own
    if (n_ghost > 0) all_rec(:, n_own + 1:n_loc) = ghosts

    ! 5. the local particles, in that order
    call particles_alloc(p, p%dim, n_loc, i)
    if (i /= 0) error stop 'sph_parallel: out of memory for the local particles'
    deallocate(par%cell)
    allocate(par%cell(n_loc))
    ! where each (owned or halo) record landed
    deallocate(perm)
    allocate(perm(n_loc))
    do k = 1, n_loc
      call particles_unpack(p, k, all_rec(:, final(k)))
      p%ghost(k) = merge(1, 0, final(k) > n_own)
      par%cell(k) = int(key(final(k)))
      perm(final(k)) = k
    end do

    ! 6. the refresh lists: my copies in the order sent, theirs in the order received
    if (allocated(par%send_idx)) deallocate(par%send_idx, par%send_ptr, par%recv_idx, par%recv_ptr)
    allocate(par%send_idx(max(1, m)), par%send_ptr(nr + 1), par%recv_idx(max(1, n_ghost)), par%recv_ptr(nr + 1))
    par%send_ptr(1) = 0
    par%recv_ptr(1) = 0
    do q = 1, nr
      par%send_ptr(q + 1) = par%send_ptr(q) + scount(q)
      par%recv_ptr(q + 1) = par%recv_ptr(q) + rcount(q)
    end do
    do k = 1, m
      par%send_idx(k) = perm(send_of(k))
    end do
    do k = 1, n_ghost
      pos_k = n_own + k
      par%recv_idx(k) = perm(pos_k)
    end do

    par%rebuild_seconds = par%rebuild_seconds + (wall_seconds() - t0)
    ! 7. the list: binning sorted particles is the identity, so cell_start and the sweep are the
    ! one-process ones (grid_restore_list relies on the same)
    call grid_resize(g, n_loc)
    g%list_valid = .false.
    call grid_update(g, p)
    call plan_rebalance(par, g, p, busy)
  end subroutine rebuild

  !> The global cell (1-based) of position x.
  integer function cell_index(g, x) result(c)
    type(grid_t), intent(in) :: g
    real(wp), intent(in) :: x(:)
    integer :: ic(max_dim)
    call grid_cell_coords(g, x, ic)
    c = 1 + ic(1) + g%nc(1) * (ic(2) + g%nc(2) * ic(3))
  end function cell_index


  !> Cell index k along axis a wrapped on a periodic axis; -1 outside a closed one.
  pure integer function neighbour_index(g, k, a) result(j)
    type(grid_t), intent(in) :: g
    integer, intent(in) :: k, a
    j = k
    if (k < 0 .or. k >= g%nc(a)) then
      j = -1
      if (g%periodic(a) == 1) j = modulo(k, g%nc(a))
    end if
  end function neighbour_index

  !> Keeps particles keep(:), in that order.
  subroutine select_particles(p, keep)
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: keep(:)
    real(wp), allocatable :: recs(:, :)
    integer :: k, rec, st
    rec = particles_record_size(p%dim)
    allocate(recs(rec, max(1, size(keep))))
    do k = 1, size(keep)
      call particles_pack(p, keep(k), recs(:, k))
    end do
    call particles_alloc(p, p%dim, size(keep), st)
    if (st /= 0) error stop 'sph_parallel: out of memory for the local particles'
    do k = 1, size(keep)
      call particles_unpack(p, k, recs(:, k))
    end do
  end subroutine select_particles

  !> perm such that key(perm) is ascending, ties in their given order (bottom-up merge sort).
  subroutine stable_sort(key, perm)
    integer(int64), intent(in) :: key(:)
    integer, allocatable, intent(out) :: perm(:)
    integer, allocatable :: tmp(:)
    integer :: n, width, lo, mid, hi, a, b, k
    n = size(key)
    allocate(perm(n), tmp(n))
    perm = [(k, k = 1, n)]
    width = 1
    do while (width < n)
      lo = 1
      do while (lo <= n)
        mid = min(lo + width - 1, n)
        hi = min(lo + 2 * width - 1, n)
        a = lo
        b = mid + 1
        do k = lo, hi
          if (a <= mid .and. (b > hi .or. key(perm(min(a, n))) <= key(perm(min(b, n))))) then
            tmp(k) = perm(a)
            a = a + 1
          else
            tmp(k) = perm(b)
            b = b + 1
          end if
        end do
        lo = hi + 1
      end do
      perm = tmp
      width = 2 * width
    end do
  end subroutine stable_sort

  subroutine ensure(buf, rec, m)
    real(wp), allocatable, intent(inout) :: buf(:, :)
    integer, intent(in) :: rec, m
    ! exactly rec per record (the messages take the whole array), room for m with a margin
    if (allocated(buf)) then
      if (size(buf, 1) == rec .and. size(buf, 2) >= m) return
      deallocate(buf)
    end if
    allocate(buf(rec, max(1, m + m / 4)))
  end subroutine ensure


end module sph_parallel
