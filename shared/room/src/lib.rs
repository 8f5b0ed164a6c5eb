//! The playroom: a rapier3d room with the agent and 1–2 objects (`playroom`), seen through the
//! agent's wgpu-rendered camera (`render`). It links no libtorch, so the actor and the Python
//! environment share it without bringing a second libtorch beside a user's own torch.

pub mod playroom;
pub mod render;
