!> What the Fortran unit testers share: a named check that prints ok/FAIL and counts failures.
module unit_checks
  implicit none
  private
  public :: check, failures
  integer :: failures = 0   !< checks failed so far
contains
  subroutine check(name, ok)
    character(len=*), intent(in) :: name
    logical, intent(in) :: ok
    print '(a,a,a)', merge('ok   ', 'FAIL ', ok), ': ', name
    if (.not. ok) failures = failures + 1
  end subroutine check
end module unit_checks
