/* QEMU mps2-an386 (Cortex-M4 with FPU): 4 MiB code SRAM at 0x0 (the vector table lives at 0),
   4 MiB SRAM at 0x20000000. cortex-m-rt's link.x puts the stack at the top of RAM. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
