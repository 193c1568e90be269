/* QEMU's MPS2 boards (AN386: Cortex-M4F, AN500: Cortex-M7): 4 MiB of ZBT SSRAM1 at 0
   holds the image, 4 MiB of ZBT SSRAM2/3 at 0x2000_0000 the data and the stack. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
