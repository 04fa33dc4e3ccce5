/* Drivers for the STR730 blocks (register map and bit positions: str730.h, from ST's headers).
 * Each function writes the registers in the order the STR73x reference manual asks for. */
#include "drivers.h"

/* ---- PRCCU: MCLK = 8 MHz quartz / 2 (DIV2) x 16 / 2 (PLL MX, DX) = 32 MHz ---- */
void prccu_init(void)
{
    PRCCU_CFR |= PRCCU_CFR_DIV2 | PRCCU_CFR_CK2_16;
    PRCCU_PLLCR = PRCCU_PLLCR_FREF_HIGH | PRCCU_PLLCR_MX16 | 1u; /* DX = 1: divide by 2 */
    while (!(PRCCU_CFR & PRCCU_CFR_LOCK))
        ;
    PRCCU_CFR |= PRCCU_CFR_CSU_CKSEL;
}

/* The PRCCU's wait-for-interrupt mode: the CPU clock stops until an interrupt. SMR holds the two
 * mode bits only, WFI and HALT, and this firmware never sets HALT: the mode is written whole
 * (both clear), without reading SMR back first before every sleep. */
void prccu_wait_for_interrupt(void) { PRCCU_SMR = 0; }

/* ---- EIC: IVR/SIR vectoring. IVR[31:16] holds the upper half of every handler's address
 * (the whole program lies in one 64 KB page of flash: the linker script checks it), SIRn[31:16]
 * the lower half of channel n's, SIRn[3:0] its priority. Reading IVR in the IRQ entry gives the
 * handler and raises CIPR to its priority; writing 1 to its IPR bit ends it (startup.S). ---- */
void eic_init(void)
{
    int n;
    EIC_ICR = 0;
    EIC_IER0 = 0;
    EIC_IER1 = 0;
    EIC_IPR0 = 0xFFFFFFFFu;
    EIC_IPR1 = 0xFFFFFFFFu;
    for (n = 0; n < 64; n++)
        EIC_SIR(n) = 0;
    EIC_IVR = (uint32_t)&eic_init & 0xFFFF0000u;
}

void eic_channel(int channel, int priority, void (*handler)(void))
{
    EIC_SIR(channel) = ((uint32_t)handler << 16) | (uint32_t)(priority & 0xF);
    if (channel < 32)
        EIC_IER0 |= 1u << channel;
    else
        EIC_IER1 |= 1u << (channel - 32);
}

void eic_enable(void) { EIC_ICR |= EIC_ICR_IRQ_EN; }

/* ---- UART: 8N1, FIFOs on; baud = MCLK / (16 BR) ---- */
void uart_init(uint32_t base, uint32_t baud)
{
    UART_CR(base) = 0;
    UART_BR(base) = (uint16_t)((MCLK_HZ + 8u * baud) / (16u * baud));
    UART_TXRSTR(base) = 0;
    UART_RXRSTR(base) = 0;
    UART_CR(base) = UART_MODE_8N | UART_STOP_1 | UART_FIFOENABLE | UART_RXENABLE | UART_RUN;
    UART_IER(base) = UART_RXNE;
}

/* ---- I2C master, standard mode: f_SCL = MCLK / (2 CC + 7) (73x_i2c.c) ---- */
void i2c_init(uint32_t base, uint32_t scl_hz)
{
    uint32_t cc = (MCLK_HZ / scl_hz - 7u) / 2u;
    I2C_CR(base) = 0;
    I2C_CR(base) = I2C_CR_PE; /* PE twice: the cell ignores the other bits on the first write */
    I2C_CR(base) = I2C_CR_PE;
    I2C_CCR(base) = (uint8_t)(cc & 0x7F);
    I2C_ECCR(base) = (uint8_t)(cc >> 7);
    I2C_CR(base) = I2C_CR_PE | I2C_CR_ACK | I2C_CR_ITE;
}

/* ---- ADC: powered, one-shot scan of channels first..first+count-1, ECH interrupt ---- */
void adc_init(void)
{
    ADC_CLR0 = 0;
    ADC_CLR1 = 0;
    ADC_CLR2 = 0;
    ADC_CLR4 &= (uint16_t)~ADC_CLR4_PD;
    ADC_PBR = 0xFFFF;
    ADC_IMR = ADC_ECH;
}

void adc_scan(int first, int count)
{
    ADC_CLR2 = (uint16_t)(((count - 1) & 0xF) << 6 | (first & 0xF));
    ADC_CLR0 |= ADC_CLR0_START;
}

/* ---- TIM: counter clock MCLK / (CR2[7:0] + 1) ---- */
void tim_free_running_us(uint32_t base)
{
    TIM_CR1(base) = 0;
    TIM_CR2(base) = (uint16_t)(MCLK_HZ / 1000000u - 1u);
    TIM_CR1(base) = TIM_CR1_EN;
}

/* PWM mode: OCAR = pulse - 4 and OCBR = period - 4 (the counter restarts at 0xFFFC, 73x_tim.c). */
void tim_pwm(uint32_t base, int prescaler, uint16_t period)
{
    TIM_CR1(base) = 0;
    TIM_CR2(base) = (uint16_t)(prescaler & 0xFF);
    TIM_OCBR(base) = (uint16_t)(period - 4u);
    TIM_OCAR(base) = 0;
    TIM_CR1(base) = TIM_CR1_PWM | TIM_CR1_OCAE | TIM_CR1_OLVLB;
    TIM_CR1(base) |= TIM_CR1_EN;
}

/* A pulse of 0 turns the output compare off (the pin stays at its inactive level: a motor off);
   1..3 ticks cannot be made with ST's - 4 and give 4 (codes 1..3 of 255: 1.6 % duty at most). */
void tim_pwm_set(uint32_t base, uint16_t pulse)
{
    if (pulse == 0) {
        TIM_CR1(base) &= (uint16_t)~TIM_CR1_OCAE;
        TIM_OCAR(base) = 0;
        return;
    }
    TIM_CR1(base) |= TIM_CR1_OCAE;
    TIM_OCAR(base) = pulse >= 4u ? (uint16_t)(pulse - 4u) : 0;
}

/* PWM-input mode: rising edge on ICAPA -> ICAR = period, falling -> ICBR = pulse width. */
void tim_pwm_input(uint32_t base, int prescaler)
{
    TIM_CR1(base) = 0;
    TIM_CR2(base) = (uint16_t)(prescaler & 0xFF);
    TIM_CR1(base) = TIM_CR1_PWMI | TIM_CR1_IEDGA;
    TIM_SR(base) = 0;
    TIM_CR1(base) |= TIM_CR1_EN;
}

/* ---- TB: a down-counter of MCLK / (PR + 1), end-of-count interrupt, reloaded from VR ---- */
void tb_init(uint32_t base, int prescaler, uint16_t reload)
{
    TB_CR(base) = 0;
    TB_PR(base) = (uint16_t)prescaler;
    TB_VR(base) = reload;
    TB_SR(base) = 0;
    TB_MR(base) = TB_EC;
    TB_CR(base) = TB_CR_START;
}

void tb_restart(uint32_t base)
{
    TB_CR(base) = 0;
    TB_SR(base) = 0;
    TB_CR(base) = TB_CR_START;
}
