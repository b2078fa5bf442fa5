!> The messages between ranks (MPI-3 through mpi_f08), the only module that names MPI.
!>
!> Built when meson finds MPI (option mpi = auto); sph_transport_serial.f90 provides the same
!> interface for one process where it does not. The communicator comes from Python as a Fortran
!> handle (mpi4py's Comm.py2f()), so the wrapped types hold integers only.
!>
!> Every collective here is exact: maxima, integer sums and copies. The floating-point sums the
!> core needs across ranks are made order-independent before they get here (sph_exact_sum).
module sph_transport
  use mpi_f08
  use sph_kinds, only: wp
  use, intrinsic :: iso_fortran_env, only: int64
  implicit none
  private
  public :: transport_t, transport_open, transport_max, transport_sum_int64, transport_alltoallv, &
            transport_bcast_int, transport_bcast_text, transport_built_with_mpi
  public :: transport_seconds, transport_sum_disjoint

  !> One communicator: its Fortran handle, this process's rank and the number of ranks.
  type transport_t
    integer :: handle = -1
    integer :: rank = 0
    integer :: nranks = 1
  end type transport_t

  logical, parameter :: transport_built_with_mpi = .true.
  !> wall seconds in the messages since the start: (1) reductions, (2) particle messages (halo, migration)
  real(wp), save :: transport_seconds(2) = 0.0_wp

contains

  subroutine transport_open(t, handle, ierr)
    type(transport_t), intent(out) :: t
    integer, intent(in) :: handle
    integer, intent(out) :: ierr
    type(MPI_Comm) :: comm
    logical :: up
    call MPI_Initialized(up, ierr)
    if (.not. up) then
      ierr = 1
      return
    end if
    comm%MPI_VAL = handle
    t%handle = handle
    call MPI_Comm_rank(comm, t%rank, ierr)
    if (ierr == 0) call MPI_Comm_size(comm, t%nranks, ierr)
  end subroutine transport_open

  pure function comm_of(t) result(comm)
    type(transport_t), intent(in) :: t
    type(MPI_Comm) :: comm
    comm%MPI_VAL = t%handle
  end function comm_of

  !> x = max over the ranks, element by element.
  subroutine transport_max(t, x)
    type(transport_t), intent(in) :: t
    real(wp), intent(inout) :: x(:)
    real(wp) :: t0
    if (t%nranks <= 1) return
    t0 = MPI_Wtime()
    call MPI_Allreduce(MPI_IN_PLACE, x, size(x), MPI_DOUBLE_PRECISION, MPI_MAX, comm_of(t))
    transport_seconds(1) = transport_seconds(1) + (MPI_Wtime() - t0)
  end subroutine transport_max

  !> a = sum over the ranks (integers: exact, order-independent).
  subroutine transport_sum_int64(t, a)
    type(transport_t), intent(in) :: t
    integer(int64), intent(inout) :: a(:)
    real(wp) :: t0
    if (t%nranks <= 1) return
    t0 = MPI_Wtime()
    call MPI_Allreduce(MPI_IN_PLACE, a, size(a), MPI_INTEGER8, MPI_SUM, comm_of(t))
    transport_seconds(1) = transport_seconds(1) + (MPI_Wtime() - t0)
  end subroutine transport_sum_int64



  !> Rank root's values everywhere.
  subroutine transport_bcast_int(t, a, root)
    type(transport_t), intent(in) :: t
    integer, intent(inout) :: a(:)
    integer, intent(in) :: root
    if (t%nranks > 1) call MPI_Bcast(a, size(a), MPI_INTEGER, root, comm_of(t))
  end subroutine transport_bcast_int

  !> Records of rec reals: send(:, sdispl(q)+1 : sdispl(q)+scount(q)) go to rank q - 1; what rank
  !> q - 1 sent here arrives, in rank order, in recv (allocated here), rcount(q) records from it.
  subroutine transport_alltoallv(t, rec, send, scount, recv, rcount)
    type(transport_t), intent(in) :: t
    integer, intent(in) :: rec
    real(wp), intent(in) :: send(:, :)
    integer, intent(in) :: scount(:)
    real(wp), allocatable, intent(inout) :: recv(:, :)
    integer, intent(out) :: rcount(:)
    integer :: sdisp(t%nranks), rdisp(t%nranks), sc(t%nranks), rc(t%nranks), q, total
    real(wp) :: t0
    t0 = MPI_Wtime()
    call MPI_Alltoall(scount, 1, MPI_INTEGER, rcount, 1, MPI_INTEGER, comm_of(t))
    sdisp(1) = 0
    rdisp(1) = 0
    do q = 2, t%nranks
      sdisp(q) = sdisp(q - 1) + scount(q - 1) * rec
      rdisp(q) = rdisp(q - 1) + rcount(q - 1) * rec
    end do
    sc = scount * rec
    rc = rcount * rec
    total = sum(rcount)
    if (allocated(recv)) then
      if (size(recv, 1) /= rec .or. size(recv, 2) < total) deallocate(recv)
    end if
    if (.not. allocated(recv)) allocate(recv(rec, max(1, total)))
    call MPI_Alltoallv(send, sc, sdisp, MPI_DOUBLE_PRECISION, recv, rc, rdisp, MPI_DOUBLE_PRECISION, comm_of(t))
    transport_seconds(2) = transport_seconds(2) + (MPI_Wtime() - t0)
  end subroutine transport_alltoallv

  !> Rank root's text everywhere (an error message, so that every rank reports the same one).
  subroutine transport_bcast_text(t, text, root)
    type(transport_t), intent(in) :: t
    character(len=*), intent(inout) :: text
    integer, intent(in) :: root
    if (t%nranks > 1) call MPI_Bcast(text, len(text), MPI_CHARACTER, root, comm_of(t))
  end subroutine transport_bcast_text

  !> x = sum over the ranks, element by element. Exact only where at most one rank holds a
  !> non-zero value (a probe sampled by the rank that owns it, zeros elsewhere).
  subroutine transport_sum_disjoint(t, x)
    type(transport_t), intent(in) :: t
    real(wp), intent(inout) :: x(:)
    real(wp) :: t0
    if (t%nranks <= 1) return
    t0 = MPI_Wtime()
    call MPI_Allreduce(MPI_IN_PLACE, x, size(x), MPI_DOUBLE_PRECISION, MPI_SUM, comm_of(t))
    transport_seconds(1) = transport_seconds(1) + (MPI_Wtime() - t0)
  end subroutine transport_sum_disjoint

end module sph_transport
