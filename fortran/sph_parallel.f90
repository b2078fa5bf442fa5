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
                           kind_fluid
  use sph_neighbours, only: grid_t, grid_update, grid_cell_coords, grid_resize, grid_max_displacement2, &
                            grid_restore_list
  use sph_timers, only: wall_seconds
  use, intrinsic :: iso_fortran_env, only: int64
  implicit none
  private
  public :: parallel_t, parallel_start, parallel_grid_update, parallel_refresh, parallel_owned_count
  public :: refresh_all, refresh_vel_visc

  integer, parameter :: refresh_all = 0, refresh_vel_visc = 1
  !> relative cost of a wall particle against a fluid one in the first column balance (walls list
  !> fluid only); later balances count list entries, plus particle_cost per particle
  real(wp), parameter :: wall_weight = 0.25_wp, particle_cost = 8.0_wp

  type parallel_t
    logical :: active = .false.
    type(transport_t) :: t
    integer, allocatable :: col_owner(:)   !< (0:nc(1)-1) rank owning each cell column
    integer, allocatable :: col_lo(:), col_hi(:)  !< (nranks) first and last column of each rank
    integer, allocatable :: cell(:)        !< (n) cell of each local particle at the last rebuild (0 before)
    !> halo refresh: to rank q - 1 go send_idx(send_ptr(q) + 1 : send_ptr(q + 1)); from it arrive the
    !> copies at recv_idx(recv_ptr(q) + 1 : recv_ptr(q + 1)), in that order
    integer, allocatable :: send_idx(:), send_ptr(:), recv_idx(:), recv_ptr(:)
    real(wp), allocatable :: sbuf(:, :), rbuf(:, :)   !< message buffers of whole records
    real(wp), allocatable :: vbuf_s(:, :), vbuf_r(:, :) !< and of the wall velocities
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
  subroutine parallel_start(par, handle, g, p, halo_depth, ierr, errmsg)
    type(parallel_t), intent(inout) :: par
    integer, intent(in) :: handle, halo_depth
    type(grid_t), intent(inout) :: g
    type(particles_t), intent(inout) :: p
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    integer :: ncol, nr, i, c, r, ic(max_dim), n_keep
    real(wp) :: weight(0:g%nc(1) - 1)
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
    if (nr > ncol .or. (g%periodic(1) == 1 .and. nr > 1 .and. ncol - (ncol / nr + 1) < 2 * par%depth)) then
      ierr = 1
      write (errmsg, '(a,i0,a,i0,a,i0,a)') 'too many ranks: the domain has ', ncol, ' neighbour-cell columns along x for ', &
        nr, ' ranks (each rank needs one column, and on a periodic axis ', 2 * par%depth, &
        ' more outside its own): use fewer ranks'
      return
    end if
    ! a valid list (a run restored from its checkpoint): the decomposition adopts it as it stands,
    ! by the cells of its build, with no rebuild now (a one-process run makes none either)
    adopt = g%list_valid
    ref = p%pos(:, 1:p%n)
    if (adopt) ref = g%pos_build(:, 1:p%n)
    ! balance the columns by particle count (all ranks hold the same particles, so they agree)
    weight = 0.0_wp
    do i = 1, p%n
      call grid_cell_coords(g, ref(:, i), ic)
      weight(ic(1)) = weight(ic(1)) + merge(1.0_wp, wall_weight, p%kind(i) == kind_fluid)
    end do
    allocate(par%col_owner(0:ncol - 1), par%col_lo(nr), par%col_hi(nr))
    allocate(par%next_owner(0:ncol - 1), par%next_lo(nr), par%next_hi(nr))
    call assign_columns(weight, nr, par%col_owner, par%col_lo, par%col_hi)
    if (g%periodic(1) == 1 .and. nr > 1) then
      do r = 1, nr
        if (par%col_hi(r) - par%col_lo(r) + 1 > ncol - 2 * par%depth) then
          ierr = 1
          write (errmsg, '(a,i0,a,i0,a)') 'the particles are too unevenly spread along x for ', nr, &
            ' ranks (one slab takes all but ', ncol - (par%col_hi(r) - par%col_lo(r) + 1), ' columns): use fewer ranks'
          return
        end if
      end do
    end if
    par%active = .true.
    if (adopt) then
      call adopt_list(par, g, p, ref, ierr, errmsg)
      return
    end if
    ! keep this rank's particles, in their order
    allocate(keep(p%n))
    n_keep = 0
    do i = 1, p%n
      call grid_cell_coords(g, p%pos(:, i), ic)
      if (par%col_owner(ic(1)) == par%t%rank) then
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
    integer :: i, k, q, nr, me, col, owner, n_keep, ic(max_dim), m, n_ghost
    integer, allocatable :: keep(:), cell(:), owner_of(:), sends(:, :)
    logical, allocatable :: ghost(:)
    real(wp), allocatable :: ref_kept(:, :)
    nr = par%t%nranks
    me = par%t%rank
    allocate(keep(p%n), cell(p%n), owner_of(p%n), ghost(p%n))
    n_keep = 0
    do i = 1, p%n
      call grid_cell_coords(g, ref(:, i), ic)
      col = ic(1)
      owner = par%col_owner(col)
      if (owner /= me .and. .not. in_halo(par, g, col, me)) cycle
      n_keep = n_keep + 1
      keep(n_keep) = i
      cell(n_keep) = 1 + ic(1) + g%nc(1) * (ic(2) + g%nc(2) * ic(3))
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
        col = column_of(g, par%cell(k))
        if (p%ghost(k) == 0 .and. q - 1 /= me .and. in_halo(par, g, col, q - 1)) then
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

  !> True where column col lies in the halo of rank r (within depth columns of its slab, not its own).
  logical function in_halo(par, g, col, r) result(yes)
    type(parallel_t), intent(in) :: par
    type(grid_t), intent(in) :: g
    integer, intent(in) :: col, r
    integer :: k
    yes = .false.
    if (par%col_owner(col) == r) return
    do k = 1, par%depth
      yes = yes .or. col == neighbour_col(g, par%col_lo(r + 1) - k) .or. col == neighbour_col(g, par%col_hi(r + 1) + k)
    end do
  end function in_halo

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
    real(wp) :: cost(0:g%nc(1) - 1), slab(par%t%nranks), new_slab(par%t%nranks), entries, spent
    integer :: i, c, r, nr, owner(0:g%nc(1) - 1), lo(par%t%nranks), hi(par%t%nranks)
    nr = par%t%nranks
    spent = busy - par%busy_last
    par%busy_last = busy
    if (nr == 1 .or. par%rebalance_tolerance <= 0.0_wp) return
    cost = 0.0_wp
    do i = 1, p%n
      if (p%ghost(i) /= 0) cycle
      c = column_of(g, par%cell(i))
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
        call parallel_refresh(par, p, refresh_all)
        return
      end if
    end if
    call rebuild(par, g, p, busy)
  end subroutine parallel_grid_update

  !> Copies the owners' current values into the halo copies (what = refresh_all: the whole
  !> record; refresh_vel_visc: the wall velocities only).
  subroutine parallel_refresh(par, p, what)
    type(parallel_t), intent(inout) :: par
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: what
    integer :: nr, q, k, m, rec, rcount(par%t%nranks), scount(par%t%nranks)
    nr = par%t%nranks
    if (nr == 1) return
    rec = particles_record_size(p%dim)
    if (what == refresh_vel_visc) rec = p%dim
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
    integer(int64), allocatable :: key(:)
    real(wp), allocatable :: own(:, :), ghosts(:, :), all_rec(:, :)
    logical :: to_q
    integer :: k2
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
      call grid_cell_coords(g, p%pos(:, i), ic)
      dest(i) = par%col_owner(ic(1))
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

    ! 3. the halo: each owned particle to every other rank whose slab borders its column
    scount = 0
    allocate(send_of(n_own * min(2, nr - 1) + 1))   ! (grown when a deeper halo needs more)
    m = 0
    do q = 1, nr
      if (q - 1 == me) cycle
      do k = 1, n_own
        col = column_of(g, new_cell(k))
        to_q = .false.
        do k2 = 1, par%depth
          to_q = to_q .or. col == neighbour_col(g, par%col_lo(q) - k2) .or. col == neighbour_col(g, par%col_hi(q) + k2)
        end do
        if (.not. to_q) cycle
        m = m + 1
        if (m > size(send_of)) call grow(send_of)
        send_of(m) = k
        scount(q) = scount(q) + 1
      end do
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

  pure integer function column_of(g, c) result(col)
    type(grid_t), intent(in) :: g
    integer, intent(in) :: c
    col = modulo(c - 1, g%nc(1))
  end function column_of

  !> Column k wrapped on a periodic x axis; -1 outside a closed one.
  pure integer function neighbour_col(g, k) result(col)
    type(grid_t), intent(in) :: g
    integer, intent(in) :: k
    col = k
    if (k < 0 .or. k >= g%nc(1)) then
      col = -1
      if (g%periodic(1) == 1) col = modulo(k, g%nc(1))
    end if
  end function neighbour_col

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

  subroutine grow(a)
    integer, allocatable, intent(inout) :: a(:)
    integer, allocatable :: b(:)
    allocate(b(2 * size(a)))
    b(1:size(a)) = a
    call move_alloc(b, a)
  end subroutine grow

end module sph_parallel
